//! Writes the small **synthetic** training folder of `hifihead_texture::detail_net::dataset::
//! write_synthetic` (dot patterns, not face maps) for a first run of `hifihead train-detail`.
//!
//! `cargo run -p hifihead-texture --example synthetic_detail_dataset -- DIR [PAIRS] [SIDE]`

fn main() {
    let mut args = std::env::args().skip(1);
    let Some(dir) = args.next() else {
        eprintln!("usage: synthetic_detail_dataset DIR [PAIRS=8] [SIDE=128]");
        std::process::exit(2);
    };
    let pairs = args.next().and_then(|a| a.parse().ok()).unwrap_or(8);
    let side = args.next().and_then(|a| a.parse().ok()).unwrap_or(128);
    if let Err(e) = hifihead_texture::detail_net::dataset::write_synthetic(std::path::Path::new(&dir), pairs, side) {
        eprintln!("error: {e}");
        std::process::exit(1);
    }
    println!("{pairs} synthetic pairs of {side}² maps in {dir}");
}
