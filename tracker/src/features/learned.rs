//! Learned dense features: the U-Net trained by `features/` (`make features`) on renders of YCB objects, run
//! through ONNX Runtime.
//!
//! # Contract
//! - The model (`features/model/pixfeat.onnx` by default) takes `image` (1, 3, H, W) RGB in [0, 1] with H and W
//!   multiples of 8 and returns `s8`, `s4`, `s2`, `s1`: (1, C, H/s, W/s), per-pixel L2-normalised, pixel `j` of
//!   stride `s` centred at full-resolution `s·j + (s − 1)/2` (the network pools 2 × 2 blocks, as
//!   [`super::ops::downsample`] does).
//! - [`LearnedExtractor::extract`] pads the image at its right and bottom to a multiple of 8 by repeating its last
//!   column and row, runs the network once, and crops each level to `⌊W/s⌋ × ⌊H/s⌋` (the size of
//!   [`super::ops::downsample`]). Outputs are the network's to float precision (tested against the Python model's
//!   on a committed fixture, 1e-5).
//! - [`FeatureExtractor::extract_level_in`]: the per-level query regions of one frame are nested (coarse levels get
//!   the widest margin) and snapped to their strides; the network runs once over the first (widest) region asked
//!   for, and a later level whose region lies inside it, at a whole number of its stride from its corner, is cut
//!   out of that pyramid — the same features computed with more context around them, not bit-equal to running on
//!   the smaller region alone (a CNN sees past a crop's border). One pyramid is kept, for the latest image.
//! - The runtime is ONNX Runtime's shared library, loaded at run time (nothing is linked or downloaded at build
//!   time): `$ORT_DYLIB_PATH`, else the library of the `onnxruntime` wheel that `make setup` installs into
//!   `.venv` ([`runtime_candidates`]). Without it, loading fails with one line naming where it looked.

use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, OnceLock};

use super::{FeatureExtractor, FeatureLevel, FeaturePyramid};
use crate::lie::ChannelMap;

/// The strides the network has outputs for, coarse to fine.
pub const MODEL_STRIDES: [u32; 4] = [8, 4, 2, 1];

/// The default model file, relative to the repository root.
pub const DEFAULT_MODEL: &str = "features/model/pixfeat.onnx";

/// Environment variable naming the ONNX Runtime shared library.
pub const DYLIB_ENV: &str = "ORT_DYLIB_PATH";

/// Why the learned extractor could not be made.
#[derive(Debug, thiserror::Error)]
pub enum LearnedError {
    /// ONNX Runtime's shared library was not found or did not load.
    #[error("learned features: ONNX Runtime not loaded ({why}); looked at {looked} (set {DYLIB_ENV} to libonnxruntime.so, or run `make setup`)")]
    Runtime {
        /// What went wrong.
        why: String,
        /// The places tried.
        looked: String,
    },
    /// The model file is missing or not a model this extractor can run.
    #[error("{}: {why} (train it with `make features`)", path.display())]
    Model {
        /// The model file.
        path: PathBuf,
        /// What went wrong.
        why: String,
    },
    /// A stride the network has no output for.
    #[error("learned features: stride {0} is not one of the network's (8, 4, 2, 1)")]
    Stride(u32),
}

/// Settings of [`LearnedExtractor`].
#[derive(Debug, Clone, PartialEq)]
pub struct LearnedConfig {
    /// The ONNX model file.
    pub model: PathBuf,
    /// Pyramid strides, coarse to fine (a subset of [`MODEL_STRIDES`]).
    pub strides: Vec<u32>,
    /// ONNX Runtime threads per inference (the extractor keeps two sessions, so that the reference's and the
    /// query's features, extracted concurrently, do not wait for each other).
    pub threads: usize,
}

impl Default for LearnedConfig {
    fn default() -> Self {
        LearnedConfig {
            model: PathBuf::from(DEFAULT_MODEL),
            strides: super::DEFAULT_STRIDES.to_vec(),
            threads: 1,
        }
    }
}

/// The places the ONNX Runtime library is looked for, in order: `$ORT_DYLIB_PATH`, then every
/// `lib/python3*/site-packages/onnxruntime/capi/libonnxruntime.so*` of the venv `.venv` in the working directory,
/// then of the venv of the source tree this was built from.
pub fn runtime_candidates() -> Vec<PathBuf> {
    let mut out = Vec::new();
    if let Some(p) = std::env::var_os(DYLIB_ENV).filter(|p| !p.is_empty()) {
        out.push(PathBuf::from(p));
    }
    let source_venv = Path::new(env!("CARGO_MANIFEST_DIR")).join("../.venv");
    for venv in [PathBuf::from(".venv"), source_venv] {
        for lib in venv_libraries(&venv) {
            if !out.contains(&lib) {
                out.push(lib);
            }
        }
    }
    out
}

/// `libonnxruntime.so*` files of the `onnxruntime` wheel in `venv`, sorted.
fn venv_libraries(venv: &Path) -> Vec<PathBuf> {
    let list = |dir: &Path, prefix: &str| -> Vec<PathBuf> {
        let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
            .into_iter()
            .flatten()
            .flatten()
            .map(|e| e.path())
            .filter(|p| p.file_name().is_some_and(|n| n.to_string_lossy().starts_with(prefix)))
            .collect();
        v.sort();
        v
    };
    list(&venv.join("lib"), "python3")
        .into_iter()
        .flat_map(|py| list(&py.join("site-packages/onnxruntime/capi"), "libonnxruntime.so"))
        .collect()
}

/// The ONNX Runtime environment, made once per process from the first loadable library.
fn environment() -> Result<&'static ort::environment::Environment, LearnedError> {
    static ENV: OnceLock<Result<ort::environment::Environment, (String, String)>> = OnceLock::new();
    let r = ENV.get_or_init(|| {
        let candidates = runtime_candidates();
        let looked = if candidates.is_empty() {
            format!(
                "${DYLIB_ENV} (unset) and .venv/lib/python3*/site-packages/onnxruntime/capi/ here and in {} (none)",
                Path::new(env!("CARGO_MANIFEST_DIR")).join("..").display()
            )
        } else {
            candidates
                .iter()
                .map(|p| p.display().to_string())
                .collect::<Vec<_>>()
                .join(", ")
        };
        let Some(path) = candidates.iter().find(|p| p.is_file()) else {
            return Err(("no library file".into(), looked));
        };
        let builder = ort::init_from(path).map_err(|e| (e.to_string(), looked.clone()))?;
        builder
            .with_name("pixtrack")
            .build()
            .map_err(|e| (e.to_string(), looked.clone()))
    });
    r.as_ref().map_err(|(why, looked)| LearnedError::Runtime {
        why: why.clone(),
        looked: looked.clone(),
    })
}

/// Whether ONNX Runtime can be loaded here (tests skip without it).
pub fn runtime_available() -> bool {
    environment().is_ok()
}

/// The pyramid computed for one region of one image ([`FeatureExtractor::extract_level_in`]).
struct Computed {
    image: Arc<ChannelMap>,
    region: [usize; 4],
    pyramid: FeaturePyramid,
}

/// The learned extractor (module doc).
pub struct LearnedExtractor {
    cfg: LearnedConfig,
    channels: usize,
    sessions: Vec<Mutex<ort::session::Session>>,
    last: Mutex<Option<Computed>>,
}

impl std::fmt::Debug for LearnedExtractor {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LearnedExtractor")
            .field("cfg", &self.cfg)
            .field("channels", &self.channels)
            .finish()
    }
}

impl LearnedExtractor {
    /// Loads the runtime (once per process) and the model of `cfg`, and checks the model's outputs on a small
    /// image.
    pub fn load(cfg: LearnedConfig) -> Result<Self, LearnedError> {
        if let Some(&s) = cfg.strides.iter().find(|s| !MODEL_STRIDES.contains(s)) {
            return Err(LearnedError::Stride(s));
        }
        let env = environment()?;
        if !cfg.model.is_file() {
            return Err(LearnedError::Model {
                path: cfg.model.clone(),
                why: "no such file".into(),
            });
        }
        let model_err = |e: ort::Error| LearnedError::Model {
            path: cfg.model.clone(),
            why: e.to_string(),
        };
        let mut sessions = Vec::new();
        for _ in 0..2 {
            let s = ort::session::Session::builder(env)
                .map_err(model_err)?
                .with_intra_threads(cfg.threads.max(1))
                .map_err(|e| model_err(e.into()))?
                .with_inter_threads(1)
                .map_err(|e| model_err(e.into()))?
                .commit_from_file(&cfg.model)
                .map_err(model_err)?;
            sessions.push(Mutex::new(s));
        }
        let mut ext = LearnedExtractor {
            cfg,
            channels: 0,
            sessions,
            last: Mutex::new(None),
        };
        let probe = ext.run_padded(&ChannelMap::zeros(8, 8, 3))?;
        ext.channels = probe[0].channels;
        if probe.iter().any(|l| l.channels != ext.channels) {
            return Err(LearnedError::Model {
                path: ext.cfg.model.clone(),
                why: "its outputs differ in channels".into(),
            });
        }
        Ok(ext)
    }

    /// The settings.
    pub fn config(&self) -> &LearnedConfig {
        &self.cfg
    }

    /// Runs the network on `rgb` (any size ≥ 1 × 1): every output of [`MODEL_STRIDES`], cropped to `⌊W/s⌋ × ⌊H/s⌋`,
    /// as channel-last maps.
    pub fn run_all(&self, rgb: &ChannelMap) -> Result<Vec<ChannelMap>, LearnedError> {
        self.run_padded(rgb)
    }

    fn run_padded(&self, rgb: &ChannelMap) -> Result<Vec<ChannelMap>, LearnedError> {
        let (w, h) = (rgb.width, rgb.height);
        let (pw, ph) = (w.max(1).div_ceil(8) * 8, h.max(1).div_ceil(8) * 8);
        // NCHW, right and bottom edges repeated
        let mut input = vec![0.0f32; 3 * pw * ph];
        if w > 0 && h > 0 {
            for y in 0..ph {
                let sy = y.min(h - 1);
                for x in 0..pw {
                    let sx = x.min(w - 1);
                    let px = &rgb.data[(sy * w + sx) * rgb.channels..];
                    for c in 0..3 {
                        input[(c * ph + y) * pw + x] = px[c.min(rgb.channels - 1)];
                    }
                }
            }
        }
        let model_err = |e: ort::Error| LearnedError::Model {
            path: self.cfg.model.clone(),
            why: e.to_string(),
        };
        let tensor = ort::value::Tensor::from_array(([1usize, 3, ph, pw], input)).map_err(model_err)?;
        // the first free session, else wait for the first
        let mut guard = self
            .sessions
            .iter()
            .find_map(|s| s.try_lock().ok())
            .unwrap_or_else(|| self.sessions[0].lock().unwrap_or_else(|p| p.into_inner()));
        let outputs = guard.run(ort::inputs!["image" => tensor]).map_err(model_err)?;
        let mut levels = Vec::new();
        for s in MODEL_STRIDES {
            let name = format!("s{s}");
            let value = outputs.get(name.as_str()).ok_or_else(|| LearnedError::Model {
                path: self.cfg.model.clone(),
                why: format!("no output {name}"),
            })?;
            let (shape, data) = value.try_extract_tensor::<f32>().map_err(model_err)?;
            let dims: Vec<usize> = shape.iter().map(|&d| d.max(0) as usize).collect();
            let s = s as usize;
            if dims.len() != 4 || dims[0] != 1 || dims[2] != ph / s || dims[3] != pw / s {
                return Err(LearnedError::Model {
                    path: self.cfg.model.clone(),
                    why: format!(
                        "output {name} has shape {dims:?}, expected [1, C, {}, {}]",
                        ph / s,
                        pw / s
                    ),
                });
            }
            let (c, lh, lw) = (dims[1], dims[2], dims[3]);
            let (ow, oh) = (w / s, h / s);
            let mut map = ChannelMap::zeros(ow, oh, c);
            for y in 0..oh {
                for x in 0..ow {
                    let dst = &mut map.data[(y * ow + x) * c..(y * ow + x + 1) * c];
                    for (k, d) in dst.iter_mut().enumerate() {
                        *d = data[(k * lh + y) * lw + x];
                    }
                }
            }
            levels.push(map);
        }
        Ok(levels)
    }

    /// The configured levels of `rgb`; a failed inference (which a loaded model does not do) is logged and
    /// gives zero features, which the optimizer treats as uninformative.
    fn pyramid(&self, rgb: &ChannelMap) -> FeaturePyramid {
        let all = match self.run_padded(rgb) {
            Ok(a) => a,
            Err(e) => {
                tracing_free_warn(&e);
                MODEL_STRIDES
                    .iter()
                    .map(|&s| ChannelMap::zeros(rgb.width / s as usize, rgb.height / s as usize, self.channels))
                    .collect()
            }
        };
        let levels = self
            .cfg
            .strides
            .iter()
            .filter_map(|&s| {
                let i = MODEL_STRIDES.iter().position(|&m| m == s)?;
                Some(FeatureLevel {
                    stride: s,
                    map: all[i].clone(),
                })
            })
            .collect();
        FeaturePyramid { levels }
    }
}

/// The tracker crate logs nothing itself; an inference error is written to stderr once.
fn tracing_free_warn(e: &LearnedError) {
    static ONCE: OnceLock<()> = OnceLock::new();
    ONCE.get_or_init(|| eprintln!("warning: {e}; features of this image are zero"));
}

impl FeatureExtractor for LearnedExtractor {
    fn name(&self) -> &str {
        "learned"
    }
    fn channels(&self) -> usize {
        self.channels
    }
    fn strides(&self) -> Vec<u32> {
        self.cfg.strides.clone()
    }
    fn extract(&self, rgb: &ChannelMap) -> FeaturePyramid {
        self.pyramid(rgb)
    }
    fn extract_level(&self, rgb: &ChannelMap, stride: u32) -> Option<FeatureLevel> {
        if !self.cfg.strides.contains(&stride) {
            return None;
        }
        self.pyramid(rgb).levels.into_iter().find(|l| l.stride == stride)
    }
    fn extract_level_in(&self, image: &Arc<ChannelMap>, region: [usize; 4], stride: u32) -> Option<FeatureLevel> {
        if !self.cfg.strides.contains(&stride) {
            return None;
        }
        let mut last = self.last.lock().unwrap_or_else(|p| p.into_inner());
        if let Some(c) = last.as_ref().filter(|c| Arc::ptr_eq(&c.image, image)) {
            if let Some(level) = cut(c, region, stride) {
                return Some(level);
            }
        }
        let pyramid = self.pyramid(&super::ops::crop(image, region));
        let level = pyramid.levels.iter().find(|l| l.stride == stride).cloned();
        *last = Some(Computed {
            image: image.clone(),
            region,
            pyramid,
        });
        level
    }
}

/// The level of `stride` over `region` cut out of the pyramid computed over `c.region`, when `region` lies inside
/// it at whole multiples of `stride` from its corner and the cut level covers `⌊w/s⌋ × ⌊h/s⌋` pixels of it.
fn cut(c: &Computed, region: [usize; 4], stride: u32) -> Option<FeatureLevel> {
    let s = stride as usize;
    let [x0, y0, w, h] = region;
    let [cx, cy, _, _] = c.region;
    if x0 < cx || y0 < cy || (x0 - cx) % s != 0 || (y0 - cy) % s != 0 {
        return None;
    }
    let level = c.pyramid.levels.iter().find(|l| l.stride == stride)?;
    let (lx, ly, lw, lh) = ((x0 - cx) / s, (y0 - cy) / s, w / s, h / s);
    if lx + lw > level.map.width || ly + lh > level.map.height {
        return None;
    }
    Some(FeatureLevel {
        stride,
        map: super::ops::crop(&level.map, [lx, ly, lw, lh]),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The committed model and fixture, or `None` (skip) when the runtime or the files are missing; under
    /// `CI=true` a missing runtime or file fails instead (`make setup` installs the runtime, the model is committed).
    fn model_or_skip() -> Option<(LearnedExtractor, PathBuf)> {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
        let model = root.join(DEFAULT_MODEL);
        let fixture = root.join("features/model/fixture.json");
        let ci = std::env::var("CI").is_ok_and(|v| v == "true");
        let ext = LearnedExtractor::load(LearnedConfig {
            model: model.clone(),
            strides: MODEL_STRIDES.to_vec(),
            threads: 1,
        });
        match ext {
            Ok(e) if fixture.is_file() => Some((e, fixture)),
            Ok(_) => {
                assert!(!ci, "CI: {} is missing", fixture.display());
                eprintln!("SKIP: {} is missing (make features)", fixture.display());
                None
            }
            Err(e) => {
                assert!(!ci, "CI: {e}");
                eprintln!("SKIP: {e}");
                None
            }
        }
    }

    #[test]
    fn outputs_equal_the_python_models_on_the_fixture() {
        let Some((ext, fixture)) = model_or_skip() else {
            return;
        };
        let meta: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&fixture).unwrap()).unwrap();
        let bytes = std::fs::read(fixture.with_file_name(meta["data"].as_str().unwrap())).unwrap();
        let floats: Vec<f32> = bytes
            .chunks_exact(4)
            .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
            .collect();
        let shape = |v: &serde_json::Value| -> Vec<usize> {
            v["shape"]
                .as_array()
                .unwrap()
                .iter()
                .map(|d| d.as_u64().unwrap() as usize)
                .collect()
        };
        let ishape = shape(&meta["input"]);
        let (h, w) = (ishape[2], ishape[3]);
        let n_in = 3 * h * w;
        let mut img = ChannelMap::zeros(w, h, 3);
        for c in 0..3 {
            for y in 0..h {
                for x in 0..w {
                    img.pixel_mut(x, y)[c] = floats[(c * h + y) * w + x];
                }
            }
        }
        let got = ext.run_all(&img).unwrap();
        let mut offset = n_in;
        let mut worst = 0.0f32;
        for (o, map) in meta["outputs"].as_array().unwrap().iter().zip(&got) {
            let s = shape(o);
            let (c, lh, lw) = (s[1], s[2], s[3]);
            assert_eq!((map.channels, map.height, map.width), (c, lh, lw), "{}", o["name"]);
            for k in 0..c {
                for y in 0..lh {
                    for x in 0..lw {
                        let want = floats[offset + (k * lh + y) * lw + x];
                        worst = worst.max((map.pixel(x, y)[k] - want).abs());
                    }
                }
            }
            offset += c * lh * lw;
        }
        assert_eq!(offset, floats.len());
        assert!(worst <= 1e-5, "max |rust − python| = {worst}");
    }

    #[test]
    fn levels_have_the_block_average_sizes_and_unit_norms() {
        let Some((ext, _)) = model_or_skip() else {
            return;
        };
        let mut img = ChannelMap::zeros(37, 21, 3);
        for (i, v) in img.data.iter_mut().enumerate() {
            *v = ((i * 7919) % 251) as f32 / 251.0;
        }
        let p = ext.extract(&img);
        let sizes: Vec<_> = p.levels.iter().map(|l| (l.stride, l.map.width, l.map.height)).collect();
        assert_eq!(sizes, vec![(8, 4, 2), (4, 9, 5), (2, 18, 10), (1, 37, 21)]);
        for l in &p.levels {
            for px in l.map.data.chunks(l.map.channels) {
                let n: f32 = px.iter().map(|v| v * v).sum();
                assert!(n <= 1.0 + 1e-4 && n > 0.5, "norm² {n} at stride {}", l.stride);
            }
        }
    }

    #[test]
    fn a_nested_region_is_cut_from_the_wider_regions_pyramid() {
        let Some((ext, _)) = model_or_skip() else {
            return;
        };
        let mut img = ChannelMap::zeros(96, 64, 3);
        for (i, v) in img.data.iter_mut().enumerate() {
            *v = ((i * 31) % 97) as f32 / 97.0;
        }
        let img = Arc::new(img);
        let wide = ext.extract_level_in(&img, [8, 8, 80, 48], 4).unwrap();
        // stride 2 inside it, at an even offset: cut from the same pyramid
        let fine = ext.extract_level_in(&img, [12, 10, 60, 40], 2).unwrap();
        let again = ext.pyramid(&crate::features::ops::crop(&img, [8, 8, 80, 48]));
        let lvl2 = again.levels.iter().find(|l| l.stride == 2).unwrap();
        assert_eq!((fine.map.width, fine.map.height), (30, 20));
        assert_eq!(fine.map.pixel(0, 0), lvl2.map.pixel(2, 1));
        assert_eq!(wide.map.width, 20);
        // an odd offset cannot be cut: computed on its own region
        let odd = ext.extract_level_in(&img, [13, 10, 60, 40], 2).unwrap();
        let own = ext
            .extract_level(&crate::features::ops::crop(&img, [13, 10, 60, 40]), 2)
            .unwrap();
        assert_eq!(odd.map.data, own.map.data);
    }

    #[test]
    fn a_missing_runtime_or_model_is_one_line_naming_the_path() {
        let e = LearnedError::Model {
            path: "x/y.onnx".into(),
            why: "no such file".into(),
        };
        assert!(e.to_string().contains("x/y.onnx") && !e.to_string().contains('\n'));
        let e = LearnedError::Runtime {
            why: "no library file".into(),
            looked: "$ORT_DYLIB_PATH (unset)".into(),
        };
        assert!(e.to_string().contains(DYLIB_ENV) && !e.to_string().contains('\n'));
        assert!(matches!(
            LearnedExtractor::load(LearnedConfig {
                strides: vec![16, 1],
                ..Default::default()
            }),
            Err(LearnedError::Stride(16))
        ));
    }
}
