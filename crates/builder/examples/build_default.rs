//! Builds the default model from an anny data folder (for timing outside cargo):
//! `build_default ANNY_DATA OUT.safetensors [--quick] [--seed S]`.

fn main() -> Result<(), Box<dyn std::error::Error>> {
    tracing_subscriber::fmt().with_writer(std::io::stderr).with_env_filter("info").init();
    let args: Vec<String> = std::env::args().collect();
    if args.len() < 3 {
        return Err("usage: build_default ANNY_DATA OUT [--quick] [--seed S]".into());
    }
    let quick = args.iter().any(|a| a == "--quick");
    let seed =
        args.iter().position(|a| a == "--seed").and_then(|i| args.get(i + 1)).and_then(|s| s.parse().ok()).unwrap_or(0);
    let opts = hifihead_builder::cache::preset(seed, quick);
    let m = hifihead_builder::build_default_model(std::path::Path::new(&args[1]), &opts)?;
    m.save(std::path::Path::new(&args[2]))?;
    eprintln!(
        "vertices {} shape {} plain {}",
        m.vertex_count(),
        m.shape_components(),
        m.shape_plain.as_ref().map_or(0, |b| b.components())
    );
    Ok(())
}
