//! Reader of dlib's DNN serialisation (`dlib::serialize(net)` of a `net_type`), as used
//! by `mmod_human_face_detector.dat` and `dlib_face_recognition_resnet_model_v1.dat`.
//!
//! # File layout (what [`parse_net`] walks)
//!
//! dlib nests its network as `loss<layerN<…<layer1<input>>>>` and serialises the
//! outermost object first, each wrapper writing its version *before* recursing into
//! its sub-network and its own parameters *after*:
//!
//! 1. `add_loss_layer` version (int 1), the loss details (`"loss_mmod_"` + options, or
//!    `"loss_metric_2"` + margin + distance threshold).
//! 2. One integer per wrapper, from the top (next to the loss) down to the input:
//!    `2` = `add_layer` (a layer with details), `1` = `add_tag_layer` or
//!    `add_skip_layer` (no body; the file says neither which nor its ID), `3` = the
//!    bottom `add_layer` whose sub-network is the input layer.
//! 3. The input layer (`"input_rgb_image_pyramid"` / `"input_rgb_image_sized"` + mean
//!    colour (+ size)).
//! 4. The bodies of the `add_layer`s from the bottom (first layer after the input) up:
//!    layer details (`"con_4"`, `"relu_"`, `"bn_con2"`, `"affine_"`, `"fc_2"`,
//!    `"max_pool_2"`, `"avg_pool_2"`, `"add_prev_"`), three bools and the (empty)
//!    cached tensors; the bottom one also has a gradient tensor and an int.
//!
//! # What [`DnnNet`] holds
//!
//! [`DnnNet::layers`] is in **forward order**: `layers[0]` consumes the input layer's
//! tensor, the last one feeds the loss. Batch-norm layers stored as `bn_con2`/`bn_fc2`
//! are converted to [`Layer::Affine`] exactly as dlib does when loading them into an
//! `affine_` (`gamma' = gamma/sqrt(running_var+eps)`, `beta' = beta - gamma'·mean`).
//!
//! Tag/skip wrappers: the file does not store tag IDs. [`parse_net`] resolves them
//! with dlib's ResNet convention (`dlib_face_recognition_resnet_model_v1`, `dnn_*`
//! examples): in forward order a lone wrapper is `tag1`; two adjacent wrappers are
//! `tag2` followed by `skip1` (from `residual_down`: `add_prev2<avg_pool<skip1<tag2<
//! block<tag1<…>>>>>>`). [`Layer::AddPrev`] then gets `tag: 2` when the most recent
//! wrapper run was such a pair, else `tag: 1`. [`DnnNet::wrapper_runs`] keeps the raw
//! information if another convention is needed.
//!
//! # Forward semantics (dlib's), for whoever runs the net
//! * tensors are NCHW `f32`; the input layer gives `(pixel - avg)/256` per channel.
//! * [`Conv`]: cross-correlation, zero padding, `out = floor((in + 2p - k)/s) + 1`.
//! * [`Layer::MaxPool`]/[`Layer::AvgPool`] with `nr == 0`/`nc == 0` pool everything;
//!   avg pooling with padding averages only the in-image samples.
//! * [`Fc`]: `out[o] = sum_i in[i]·weights[i*num_outputs + o] (+ bias[o])`, input
//!   flattened over `k, nr, nc`.
//! * [`Layer::AddPrev`]: output = this input + output of the tagged layer. dlib adds
//!   tensors of different shapes: the result has the larger size in every dimension
//!   and each operand is zero-extended (the ResNet's `residual_down` adds a 32-channel
//!   pooled tensor to a 64-channel block output this way).

use std::path::Path;

use super::ser::{Reader, R};
use crate::error::{DlibFormatError, FaceError, FormatProblem};

/// A whole dlib network: loss, input and layers in forward order.
#[derive(Debug, Clone, PartialEq)]
pub struct DnnNet {
    pub loss: LossLayer,
    pub input: InputLayer,
    /// Layers in forward order (`layers[0]` reads the input tensor).
    pub layers: Vec<Layer>,
    /// Raw wrapper structure, for diagnostics: for each layer that has parameters or a
    /// version string (each `add_layer`, in forward order), how many tag/skip wrappers
    /// (version-1 objects) sat directly below it. `layers` already holds them resolved
    /// as [`Layer::Tag`]/[`Layer::Skip`].
    pub wrapper_runs: Vec<usize>,
}

/// The loss layer on top of the network.
#[derive(Debug, Clone, PartialEq)]
pub enum LossLayer {
    /// `loss_mmod_`: the CNN face detector.
    Mmod(MmodOptions),
    /// `loss_metric_`: the face descriptor (output = 128-D embedding).
    Metric { margin: f32, distance_threshold: f32 },
}

/// `mmod_options` as stored.
#[derive(Debug, Clone, PartialEq)]
pub struct MmodOptions {
    pub detector_windows: Vec<DetectorWindow>,
    pub loss_per_false_alarm: f64,
    pub loss_per_missed_target: f64,
    pub truth_match_iou_threshold: f64,
    pub overlaps_nms: BoxOverlap,
    pub overlaps_ignore: BoxOverlap,
    /// `use_image_pyramid::yes` (always true for version 1 files).
    pub assume_image_pyramid: bool,
    pub use_bounding_box_regression: bool,
    pub bbr_lambda: f64,
}

/// One sliding-window shape of the MMOD detector (pixels in the input image).
#[derive(Debug, Clone, PartialEq)]
pub struct DetectorWindow {
    pub width: u64,
    pub height: u64,
    pub label: String,
}

/// dlib's `test_box_overlap`: two boxes overlap when IoU > `iou_thresh` or either
/// covers more than `percent_covered_thresh` of the other.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoxOverlap {
    pub iou_thresh: f64,
    pub percent_covered_thresh: f64,
}

/// The input layer.
#[derive(Debug, Clone, PartialEq)]
pub enum InputLayer {
    /// `input_rgb_image_pyramid<pyramid_down<6>>`: tiles an image pyramid into one
    /// tensor (see `detect.rs`).
    RgbImagePyramid { avg_rgb: [f32; 3], pyramid_padding: u32, pyramid_outer_padding: u32 },
    /// `input_rgb_image_sized<N>`: an `nr × nc` RGB image.
    RgbImageSized { avg_rgb: [f32; 3], nr: u32, nc: u32 },
    /// `input_rgb_image`: any size.
    RgbImage { avg_rgb: [f32; 3] },
}

/// A convolution (`con_`). `weights` is `[num_filters][k][nr][nc]` row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct Conv {
    pub num_filters: usize,
    /// Input channels.
    pub k: usize,
    pub nr: usize,
    pub nc: usize,
    pub stride_y: usize,
    pub stride_x: usize,
    pub padding_y: usize,
    pub padding_x: usize,
    pub weights: Vec<f32>,
    pub bias: Vec<f32>,
}

/// A fully connected layer (`fc_`). `weights` is `[num_inputs][num_outputs]` row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct Fc {
    pub num_outputs: usize,
    pub num_inputs: usize,
    pub weights: Vec<f32>,
    pub bias: Option<Vec<f32>>,
}

/// Per-channel (conv mode) or per-element (fc mode) `x·gamma + beta`.
#[derive(Debug, Clone, PartialEq)]
pub struct Affine {
    /// true: one gamma/beta per channel; false (fc mode): one per element of `k·nr·nc`.
    pub conv_mode: bool,
    pub gamma: Vec<f32>,
    pub beta: Vec<f32>,
}

/// Max/avg pooling window. `nr == 0 && nc == 0` means "the whole input".
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pool {
    pub nr: usize,
    pub nc: usize,
    pub stride_y: usize,
    pub stride_x: usize,
    pub padding_y: usize,
    pub padding_x: usize,
}

/// One layer, in forward order.
#[derive(Debug, Clone, PartialEq)]
pub enum Layer {
    Conv(Conv),
    Fc(Fc),
    Affine(Affine),
    Relu,
    MaxPool(Pool),
    AvgPool(Pool),
    /// Remember the current tensor under this tag id (output = input).
    Tag {
        id: u32,
    },
    /// Replace the current tensor by the one remembered under `id`.
    Skip {
        id: u32,
    },
    /// Current tensor + tensor remembered under `tag`.
    AddPrev {
        tag: u32,
    },
}

impl DnnNet {
    /// Count of layers of each simple kind, for logs and tests: (conv, affine, relu, fc).
    pub fn summary(&self) -> String {
        let mut s = Vec::new();
        for l in &self.layers {
            s.push(match l {
                Layer::Conv(c) => format!("con{}x{}x{}/s{}p{}", c.num_filters, c.nr, c.nc, c.stride_y, c.padding_y),
                Layer::Fc(f) => format!("fc{}", f.num_outputs),
                Layer::Affine(_) => "affine".into(),
                Layer::Relu => "relu".into(),
                Layer::MaxPool(p) => format!("max{}x{}/s{}", p.nr, p.nc, p.stride_y),
                Layer::AvgPool(p) => format!("avg{}x{}/s{}", p.nr, p.nc, p.stride_y),
                Layer::Tag { id } => format!("tag{id}"),
                Layer::Skip { id } => format!("skip{id}"),
                Layer::AddPrev { tag } => format!("add_prev{tag}"),
            });
        }
        s.join(" ")
    }
}

/// Read a dlib DNN file from disk.
pub fn read_net(path: impl AsRef<Path>) -> Result<DnnNet, FaceError> {
    let path = path.as_ref();
    let data = std::fs::read(path).map_err(|source| FaceError::Io { path: path.to_path_buf(), source })?;
    parse_net(&data).map_err(|e| FaceError::malformed(path, "dnn", e))
}

/// Parse a dlib DNN from bytes (see the module docs for the layout).
pub fn parse_net(data: &[u8]) -> Result<DnnNet, DlibFormatError> {
    let mut r = Reader::new(data);
    r.expect_version("add_loss_layer version", &[1])?;
    let loss = read_loss(&mut r)?;

    // Wrapper versions, top to bottom.
    let mut wrappers: Vec<i64> = Vec::new();
    loop {
        if wrappers.len() > 100_000 {
            return Err(r.err(FormatProblem::OutOfRange {
                what: "layer count",
                value: wrappers.len() as i128,
                limit: "100000",
            }));
        }
        let v = r.expect_version("layer wrapper version", &[1, 2, 3])?;
        wrappers.push(v);
        if v == 3 {
            break;
        }
    }
    let input = read_input(&mut r)?;

    // Bottom-up: the last wrapper (version 3) is the first layer.
    let mut layers: Vec<Layer> = Vec::new();
    let mut wrapper_runs = Vec::new();
    let mut run = 0usize; // consecutive version-1 wrappers seen (forward order)
    let mut last_pair = false;
    let mut first = true;
    for &v in wrappers.iter().rev() {
        if v == 1 {
            run += 1;
            continue;
        }
        if run > 0 {
            match run {
                1 => {
                    layers.push(Layer::Tag { id: 1 });
                    last_pair = false;
                }
                2 => {
                    layers.push(Layer::Tag { id: 2 });
                    layers.push(Layer::Skip { id: 1 });
                    last_pair = true;
                }
                n => {
                    return Err(r.err(FormatProblem::Invalid {
                        what: "tag/skip wrappers",
                        detail: format!("{n} adjacent tag/skip wrappers: not a known residual layout"),
                    }))
                }
            }
        }
        wrapper_runs.push(run);
        run = 0;
        let layer = read_layer(&mut r)?;
        read_wrapper_tail(&mut r, first)?;
        first = false;
        if let Layer::AddPrev { .. } = layer {
            layers.push(Layer::AddPrev { tag: if last_pair { 2 } else { 1 } });
            last_pair = false;
        } else {
            layers.push(layer);
        }
    }
    if run > 0 {
        return Err(r.err(FormatProblem::Invalid {
            what: "tag/skip wrappers",
            detail: "tag/skip wrapper directly below the loss layer".into(),
        }));
    }
    r.finish()?;
    let net = DnnNet { loss, input, layers, wrapper_runs };
    check_shapes(&net).map_err(|detail| DlibFormatError {
        offset: data.len() as u64,
        problem: FormatProblem::Invalid { what: "network", detail },
    })?;
    Ok(net)
}

fn read_overlap(r: &mut Reader) -> R<BoxOverlap> {
    Ok(BoxOverlap {
        iou_thresh: r.finite("test_box_overlap iou")?,
        percent_covered_thresh: r.finite("test_box_overlap covered")?,
    })
}

fn read_loss(r: &mut Reader) -> R<LossLayer> {
    let v = r.expect_string("loss layer", &["loss_mmod_", "loss_metric_", "loss_metric_2"])?;
    match v.as_str() {
        "loss_mmod_" => {
            let ver = r.expect_version("mmod_options version", &[1, 2, 3, 4])?;
            let detector_windows = if ver == 1 {
                let width = r.u64("detector width")?;
                let height = r.u64("detector height")?;
                vec![DetectorWindow { width, height, label: String::new() }]
            } else {
                let n = r.size("detector window count", 10_000)?;
                let mut w = Vec::with_capacity(n);
                for _ in 0..n {
                    let dv = r.expect_version("detector_window_details version", &[1, 2])?;
                    let width = r.u64("detector width")?;
                    let height = r.u64("detector height")?;
                    let label = if dv == 2 { r.string("detector label")? } else { String::new() };
                    w.push(DetectorWindow { width, height, label });
                }
                w
            };
            if detector_windows.iter().any(|w| w.width == 0 || w.height == 0 || w.width > 100_000 || w.height > 100_000)
            {
                return Err(r.err(FormatProblem::Invalid {
                    what: "detector window",
                    detail: "zero or absurd window size".into(),
                }));
            }
            let loss_per_false_alarm = r.finite("loss_per_false_alarm")?;
            let loss_per_missed_target = r.finite("loss_per_missed_target")?;
            let truth_match_iou_threshold = r.finite("truth_match_iou_threshold")?;
            let overlaps_nms = read_overlap(r)?;
            let overlaps_ignore = read_overlap(r)?;
            let mut assume_image_pyramid = true;
            if ver >= 3 {
                assume_image_pyramid = r.int_in("assume_image_pyramid", 0, 255)? != 0;
            }
            let (mut use_bounding_box_regression, mut bbr_lambda) = (false, 100.0);
            if ver >= 4 {
                use_bounding_box_regression = r.bool("use_bounding_box_regression")?;
                bbr_lambda = r.finite("bbr_lambda")?;
            }
            Ok(LossLayer::Mmod(MmodOptions {
                detector_windows,
                loss_per_false_alarm,
                loss_per_missed_target,
                truth_match_iou_threshold,
                overlaps_nms,
                overlaps_ignore,
                assume_image_pyramid,
                use_bounding_box_regression,
                bbr_lambda,
            }))
        }
        "loss_metric_2" => Ok(LossLayer::Metric {
            margin: r.finite("loss_metric margin")? as f32,
            distance_threshold: r.finite("loss_metric distance threshold")? as f32,
        }),
        _ => Ok(LossLayer::Metric { margin: 0.04, distance_threshold: 0.6 }),
    }
}

fn read_avg(r: &mut Reader) -> R<[f32; 3]> {
    Ok([r.finite("avg_red")? as f32, r.finite("avg_green")? as f32, r.finite("avg_blue")? as f32])
}

fn read_input(r: &mut Reader) -> R<InputLayer> {
    let v = r.expect_string(
        "input layer",
        &["input_rgb_image_pyramid", "input_rgb_image_pyramid2", "input_rgb_image_sized", "input_rgb_image"],
    )?;
    match v.as_str() {
        "input_rgb_image_pyramid" => {
            Ok(InputLayer::RgbImagePyramid { avg_rgb: read_avg(r)?, pyramid_padding: 10, pyramid_outer_padding: 11 })
        }
        "input_rgb_image_pyramid2" => Ok(InputLayer::RgbImagePyramid {
            avg_rgb: read_avg(r)?,
            pyramid_padding: r.size("pyramid_padding", 100_000)? as u32,
            pyramid_outer_padding: r.size("pyramid_outer_padding", 100_000)? as u32,
        }),
        "input_rgb_image_sized" => {
            let avg_rgb = read_avg(r)?;
            let nr = r.size("input nr", 100_000)? as u32;
            let nc = r.size("input nc", 100_000)? as u32;
            Ok(InputLayer::RgbImageSized { avg_rgb, nr, nc })
        }
        _ => Ok(InputLayer::RgbImage { avg_rgb: read_avg(r)? }),
    }
}

/// The bools and cached tensors an `add_layer` writes after its details.
fn read_wrapper_tail(r: &mut Reader, bottom: bool) -> R<()> {
    r.bool("this_layer_setup_called")?;
    r.bool("gradient_input_is_stale")?;
    r.bool("get_output_and_gradient_input_disabled")?;
    r.tensor("x_grad")?;
    r.tensor("cached_output")?;
    r.tensor(if bottom { "grad_final" } else { "params_grad" })?;
    if bottom {
        r.i64("sample_expansion_factor")?;
    }
    Ok(())
}

fn dims(s: [usize; 4]) -> usize {
    s.iter().product()
}

fn slice_params(r: &Reader, params: &[f32], offset: usize, len: usize, what: &'static str) -> R<Vec<f32>> {
    params.get(offset..offset + len).map(|s| s.to_vec()).ok_or_else(|| {
        r.err(FormatProblem::Invalid {
            what,
            detail: format!("parameter tensor has {} values, need {}", params.len(), offset + len),
        })
    })
}

fn read_multipliers(r: &mut Reader) -> R<()> {
    for _ in 0..4 {
        r.f64("learning rate/weight decay multiplier")?;
    }
    Ok(())
}

fn read_pool(r: &mut Reader) -> R<Pool> {
    let nr = r.size("pool nr", 100_000)?;
    let nc = r.size("pool nc", 100_000)?;
    let stride_y = r.size("pool stride_y", 100_000)?;
    let stride_x = r.size("pool stride_x", 100_000)?;
    let padding_y = r.size("pool padding_y", 100_000)?;
    let padding_x = r.size("pool padding_x", 100_000)?;
    if stride_x == 0 || stride_y == 0 {
        return Err(r.err(FormatProblem::Invalid { what: "pool", detail: "zero stride".into() }));
    }
    Ok(Pool { nr, nc, stride_y, stride_x, padding_y, padding_x })
}

fn read_layer(r: &mut Reader) -> R<Layer> {
    let start = r.pos();
    let v = r.string("layer version string")?;
    match v.as_str() {
        "con_4" => {
            let (_, params) = r.tensor("con params")?;
            let num_filters = r.size("con num_filters", 1 << 20)?;
            let nr = r.size("con nr", 10_000)?;
            let nc = r.size("con nc", 10_000)?;
            let stride_y = r.size("con stride_y", 10_000)?;
            let stride_x = r.size("con stride_x", 10_000)?;
            let padding_y = r.size("con padding_y", 10_000)?;
            let padding_x = r.size("con padding_x", 10_000)?;
            let fshape = r.alias_tensor("con filters")?;
            let bshape = r.alias_tensor("con biases")?;
            read_multipliers(r)?;
            if stride_x == 0 || stride_y == 0 || nr == 0 || nc == 0 {
                return Err(r.err(FormatProblem::Invalid { what: "con", detail: "zero stride or filter size".into() }));
            }
            if fshape[0] != num_filters || fshape[2] != nr || fshape[3] != nc {
                return Err(r.err(FormatProblem::Invalid {
                    what: "con filters",
                    detail: format!("filter shape {fshape:?} does not match {num_filters}x?x{nr}x{nc}"),
                }));
            }
            let nf = dims(fshape);
            let weights = slice_params(r, &params, 0, nf, "con params")?;
            let bias = slice_params(r, &params, nf, dims(bshape), "con params")?;
            if bias.len() != num_filters {
                return Err(r.err(FormatProblem::Invalid {
                    what: "con biases",
                    detail: format!("{} biases for {num_filters} filters", bias.len()),
                }));
            }
            Ok(Layer::Conv(Conv {
                num_filters,
                k: fshape[1],
                nr,
                nc,
                stride_y,
                stride_x,
                padding_y,
                padding_x,
                weights,
                bias,
            }))
        }
        "fc_2" => {
            let num_outputs = r.size("fc num_outputs", 1 << 24)?;
            let num_inputs = r.size("fc num_inputs", 1 << 28)?;
            let (_, params) = r.tensor("fc params")?;
            let wshape = r.alias_tensor("fc weights")?;
            let bshape = r.alias_tensor("fc biases")?;
            let bias_mode = r.int_in("fc bias mode", 0, 1)?;
            read_multipliers(r)?;
            let nw = dims(wshape);
            if nw != num_inputs * num_outputs {
                return Err(r.err(FormatProblem::Invalid {
                    what: "fc weights",
                    detail: format!("{nw} weights for {num_inputs}x{num_outputs}"),
                }));
            }
            let weights = slice_params(r, &params, 0, nw, "fc params")?;
            // FC_HAS_BIAS = 0, FC_NO_BIAS = 1.
            let bias =
                if bias_mode == 0 { Some(slice_params(r, &params, nw, dims(bshape), "fc params")?) } else { None };
            Ok(Layer::Fc(Fc { num_outputs, num_inputs, weights, bias }))
        }
        "relu_" => Ok(Layer::Relu),
        "add_prev_" => Ok(Layer::AddPrev { tag: 0 }),
        "max_pool_2" => Ok(Layer::MaxPool(read_pool(r)?)),
        "avg_pool_2" => Ok(Layer::AvgPool(read_pool(r)?)),
        "affine_" | "affine_2" => {
            let (_, params) = r.tensor("affine params")?;
            let g = r.alias_tensor("affine gamma")?;
            let b = r.alias_tensor("affine beta")?;
            let mode = r.int_in("affine mode", 0, 1)?;
            if v == "affine_2" {
                r.bool("affine disabled")?;
            }
            let ng = dims(g);
            if dims(b) != ng {
                return Err(
                    r.err(FormatProblem::Invalid { what: "affine", detail: "gamma and beta sizes differ".into() })
                );
            }
            Ok(Layer::Affine(Affine {
                // CONV_MODE = 0, FC_MODE = 1.
                conv_mode: mode == 0,
                gamma: slice_params(r, &params, 0, ng, "affine params")?,
                beta: slice_params(r, &params, ng, ng, "affine params")?,
            }))
        }
        "bn_con2" | "bn_fc2" => {
            let (_, params) = r.tensor("bn params")?;
            let g = r.alias_tensor("bn gamma")?;
            let b = r.alias_tensor("bn beta")?;
            let _means = r.tensor("bn means")?;
            let _invstds = r.tensor("bn invstds")?;
            let (_, running_means) = r.tensor("bn running_means")?;
            let (_, running_variances) = r.tensor("bn running_variances")?;
            r.u64("bn num_updates")?;
            r.u64("bn running_stats_window_size")?;
            read_multipliers(r)?;
            let eps = r.finite("bn eps")?;
            let ng = dims(g);
            if dims(b) != ng || running_means.len() != ng || running_variances.len() != ng {
                return Err(r.err(FormatProblem::Invalid {
                    what: "bn",
                    detail: "gamma/beta/running statistics sizes differ".into(),
                }));
            }
            let gamma0 = slice_params(r, &params, 0, ng, "bn params")?;
            let beta0 = slice_params(r, &params, ng, ng, "bn params")?;
            let mut gamma = Vec::with_capacity(ng);
            let mut beta = Vec::with_capacity(ng);
            for i in 0..ng {
                let gi = gamma0[i] / (running_variances[i] + eps as f32).sqrt();
                gamma.push(gi);
                beta.push(beta0[i] - gi * running_means[i]);
            }
            Ok(Layer::Affine(Affine { conv_mode: v == "bn_con2", gamma, beta }))
        }
        _ => Err(DlibFormatError { offset: start as u64, problem: FormatProblem::Version { what: "layer", found: v } }),
    }
}

/// Propagate channel counts to check that consecutive layers fit together.
fn check_shapes(net: &DnnNet) -> Result<(), String> {
    let mut k = 3usize;
    let mut tags: Vec<(u32, usize)> = Vec::new();
    for (i, l) in net.layers.iter().enumerate() {
        match l {
            Layer::Conv(c) => {
                if c.k != k {
                    return Err(format!("layer {i}: conv expects {} channels, gets {k}", c.k));
                }
                k = c.num_filters;
            }
            Layer::Affine(a) => {
                if a.conv_mode && a.gamma.len() != k {
                    return Err(format!("layer {i}: affine has {} channels, gets {k}", a.gamma.len()));
                }
            }
            Layer::Fc(f) => {
                if f.num_inputs % k.max(1) != 0 && k != 0 {
                    return Err(format!("layer {i}: fc inputs {} vs {k} channels", f.num_inputs));
                }
                k = f.num_outputs;
            }
            Layer::Tag { id } => tags.push((*id, k)),
            Layer::Skip { id } | Layer::AddPrev { tag: id } => {
                let Some(&(_, kk)) = tags.iter().rev().find(|t| t.0 == *id) else {
                    return Err(format!("layer {i}: refers to tag{id} which is not defined"));
                };
                if let Layer::Skip { .. } = l {
                    k = kk;
                } else {
                    // dlib zero-extends the smaller operand.
                    k = k.max(kk);
                }
            }
            Layer::Relu | Layer::MaxPool(_) | Layer::AvgPool(_) => {}
        }
    }
    Ok(())
}
