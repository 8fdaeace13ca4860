//! The `pixtrack` method as the harness runs it: per object a reference renderer (behind the reference cache), the
//! object's alignment points, a feature extractor and the alignment configuration; per frame `tracker::align::refine`
//! from the previous estimate.
//!
//! Template: `nerf` (the paper's method) renders the object asset's baked NeRF grid
//! ([`tracker::align::BakedGridRenderer`]) and aligns at the asset's NeRF-filtered surface points; `mesh` renders
//! the textured YCB mesh (frame Y) with [`tracker::raster::MeshRenderer`] and aligns at a voxel subsample of its
//! vertices — the mesh-template ablation, usable before an object's NeRF exists.
//!
//! Reference: [`ReferenceSource::Render`] renders the template at the previous estimate (PixTrack);
//! [`ReferenceSource::StaticKeyframe`] takes the nearest static training view instead ([`crate::keyframes`]; PixLoc
//! used for tracking as-is, `--method keyframes`), aligning at points back-projected from the keyframes' depth.
//!
//! Device: with [`PixTrackConfig::device`] `gpu` the NeRF template's render and the gradient pyramids run on the
//! [`Accelerator`] given to [`PixTrackMethod::with_accelerator`] (the `gpu` crate's); the mesh template, keyframes,
//! raw-colour features and everything after the features stay on the CPU.

use crate::error::{HarnessError, Result};
use crate::keyframes::KeyframeRenderer;
use crate::occluders::Occluders;
use crate::protocol::{StepInfo, TrackStep};
use crate::run::{Method, Mode};
use datasets::models::{load_mesh_y, load_object_model, ModelFrames};
use datasets::sequence::Frame;
use geometry::Pose;
use nalgebra::Point3;
use serde::{Deserialize, Serialize};
use std::path::PathBuf;
use std::sync::Arc;
use tracker::align::config::ConfigError;
use tracker::align::{
    refine, AlignConfig, BakedGridRenderer, CacheConfig, CachedRenderer, QueryFrame, ReferenceRenderer, ReferenceView,
    RefineError, RefineReport, RenderError, Termination,
};
use tracker::device::{Accelerator, Device};
use tracker::features::{
    FeatureExtractor, GradientConfig, GradientExtractor, LearnedConfig, LearnedExtractor, RgbExtractor,
};
use tracker::lie::ChannelMap;
use tracker::nerf::ObjectAsset;
use tracker::raster::MeshRenderer;

/// Which features the tracker aligns.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Features {
    /// The illumination-robust gradient descriptor (default).
    Gradient,
    /// Raw colour (ablation).
    Rgb,
    /// The U-Net trained on renders by `features/` (`make features`), run through ONNX Runtime
    /// ([`tracker::features::LearnedExtractor`]; model: [`PixTrackConfig::learned_model`]).
    Learned,
}

/// The reference the tracker renders at the previous pose.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Template {
    /// The object's baked NeRF (asset folder `<assets>/<object>/`, from `pixtrack nerf train`).
    Nerf,
    /// The textured YCB mesh.
    Mesh,
}

/// Where the reference of each frame comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ReferenceSource {
    /// The template rendered at the previous estimate (the paper's method).
    #[default]
    Render,
    /// The nearest static training view (`<assets>/<object>/<keyframes_subdir>`), whatever the template.
    StaticKeyframe,
}

/// Where the NeRF asset's calibrated scale ([`tracker::nerf::Manifest::scale`], `pixtrack nerf calibrate`) applies.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum NerfScale {
    /// In RGB only, where the picture's size alone decides the object's distance (default). With depth the
    /// depth decides it, and the scaled picture was measured to cost the bottles' rotation
    /// (`results/basin_notes.md`).
    #[default]
    Rgb,
    /// In both modes.
    All,
    /// Nowhere: the NeRF as trained.
    Off,
}

impl NerfScale {
    /// Whether the calibrated scale is used when tracking in `mode`.
    pub fn applies(self, mode: Mode) -> bool {
        match self {
            NerfScale::Rgb => mode == Mode::Rgb,
            NerfScale::All => true,
            NerfScale::Off => false,
        }
    }
}

fn default_strides() -> Vec<u32> {
    tracker::features::DEFAULT_STRIDES.to_vec()
}

/// Query region-of-interest margin (full-resolution pixels) for a pyramid with `strides`: at least 12 pixels of
/// the coarsest level, the support the default margin of 48 px gives stride 4 (σ_pre + 3σ_window of the gradient
/// descriptor, measured in `AlignConfig::query_roi_margin`); `None` (whole-frame features) stays `None`.
pub fn roi_margin_for(margin: Option<u32>, strides: &[u32]) -> Option<u32> {
    let coarsest = strides.iter().copied().max().unwrap_or(1);
    margin.map(|m| m.max(12 * coarsest))
}

fn default_keyframes_subdir() -> String {
    "views".into()
}

/// Configuration of the method (written next to every result).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PixTrackConfig {
    /// Reference template.
    pub template: Template,
    /// Where the NeRF asset's calibrated scale is used (the mesh template has none).
    #[serde(default)]
    pub nerf_scale: NerfScale,
    /// Folder of the object assets (`<assets>/<object>/manifest.json`), for the NeRF template.
    pub assets: PathBuf,
    /// Alignment settings (every ablation is a switch there).
    pub align: AlignConfig,
    /// Reference cache; `None` renders every frame.
    pub cache: Option<CacheConfig>,
    /// Feature extractor.
    pub features: Features,
    /// The learned extractor's ONNX model; `None`: `features/model/pixfeat.onnx` (relative to the working
    /// directory), the committed one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub learned_model: Option<PathBuf>,
    /// Alignment points: one mesh vertex per voxel of this fraction of the diameter.
    pub point_voxel_fraction: f64,
    /// Texture downsampling factor at load (the 4096² YCB textures alias at tracking scale).
    pub texture_downsample: u32,
    /// Feature pyramid strides of RGB tracking, coarse to fine (default `[4, 2, 1]`; `align.query_roi_margin` is
    /// raised to cover the coarsest level's support, [`roi_margin_for`]). `[8, 4, 2, 1]` widens the RGB basin on
    /// the real frames but makes RGB *tracking* worse over 600 frames (measured on the twins,
    /// `results/basin_notes.md`: mustard 2 → 51 relocalisations, cracker 29 → 45), so RGB keeps `[4, 2, 1]`.
    #[serde(default = "default_strides")]
    pub strides: Vec<u32>,
    /// Feature pyramid of RGB-D tracking; `None` uses [`Self::strides`] (what configs written before this field
    /// read as). Default `[8, 4, 2, 1]`: on the real 0050/000629 at 2 cm / 5° it lifts the drill from 73 to 83 %
    /// (cracker 97 %, mustard 100 % either way), and over the 600-frame twin tracks it leaves RGB-D ADD < 15 %
    /// unchanged (AUC within 0.003), measured in `results/basin_notes.md`.
    #[serde(default)]
    pub strides_rgbd: Option<Vec<u32>>,
    /// Settings of the gradient extractor other than its pyramid (`None` keeps `GradientConfig`'s default).
    #[serde(default)]
    pub gradient: GradientOverrides,
    /// Motion model of the starting pose of each frame: 0 starts at the previous estimate (the paper's method);
    /// `v` > 0 starts at the previous estimate moved by `v` times the last frame-to-frame motion (constant
    /// velocity for 1), rotation and translation scaled separately (`Δ = T_{t−1}·T_{t−2}⁻¹`, camera frame).
    #[serde(default)]
    pub velocity_factor: f64,
    /// Rendered template or static keyframe as the reference.
    #[serde(default)]
    pub reference: ReferenceSource,
    /// Keyframe folder inside an object's asset folder (training views with `transforms.json`), for
    /// [`ReferenceSource::StaticKeyframe`].
    #[serde(default = "default_keyframes_subdir")]
    pub keyframes_subdir: String,
    /// Runs of other objects whose estimates may hide this one (`pixtrack eval --occluders`: run folders or their
    /// `frames.csv`): at each frame their estimates there are rasterised into `QueryFrame::occluder_depth`, and the
    /// occlusion mask gives the points behind them no weight, in RGB as in RGB-D ([`crate::occluders`]). Empty
    /// (the default): no other object is known.
    #[serde(default)]
    pub occluder_runs: Vec<PathBuf>,
    /// Where the NeRF template's reference render and the gradient feature pyramids run: `cpu` (default) or `gpu`
    /// (the accelerator given to [`PixTrackMethod::with_accelerator`]; `--device`, which resolves `auto`).
    #[serde(default)]
    pub device: Device,
    /// The adapter that ran them with `device: gpu` (name, API, kind), as `--device` found it; a record, not a
    /// setting (`None` on the CPU).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub adapter: Option<String>,
}

/// Overrides of the gradient extractor's settings ([`GradientConfig`]); unset fields keep its defaults.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GradientOverrides {
    /// Pre-smoothing σ, level pixels.
    pub sigma_pre: Option<f32>,
    /// Local mean / variance window σ, level pixels.
    pub sigma_window: Option<f32>,
    /// Contrast floor ε.
    pub contrast_floor: Option<f32>,
    /// Chromaticity instead of colour ([`GradientConfig::chromaticity`]).
    pub chromaticity: Option<bool>,
}

impl GradientOverrides {
    /// The extractor configuration with pyramid `strides` and these overrides.
    pub fn config(&self, strides: Vec<u32>) -> GradientConfig {
        let d = GradientConfig::default();
        GradientConfig {
            strides,
            sigma_pre: self.sigma_pre.unwrap_or(d.sigma_pre),
            sigma_window: self.sigma_window.unwrap_or(d.sigma_window),
            contrast_floor: self.contrast_floor.unwrap_or(d.contrast_floor),
            chromaticity: self.chromaticity.unwrap_or(d.chromaticity),
            ..d
        }
    }
}

impl PixTrackConfig {
    /// The feature pyramid (coarse to fine) used in `mode`.
    pub fn strides_for(&self, mode: Mode) -> &[u32] {
        match (mode, &self.strides_rgbd) {
            (Mode::Rgbd, Some(s)) => s,
            _ => &self.strides,
        }
    }
    /// Sets one pyramid for both modes (what `--strides` does).
    pub fn set_strides(&mut self, strides: Vec<u32>) {
        self.strides = strides;
        self.strides_rgbd = None;
    }

    /// Refuses a configuration that cannot track, naming the field (a dotted path from the configuration's root,
    /// as `--method-json` writes it): an empty pyramid (`strides`, `strides_rgbd`) or one that is not positive and
    /// decreasing, a non-positive point voxel or texture factor, a negative or non-finite motion factor, cache
    /// thresholds that are not numbers ≥ 0 or a cache of no view, gradient settings that are not finite, and what
    /// [`AlignConfig::validate`] refuses (empty or all-zero iteration caps, non-positive damping, …).
    pub fn validate(&self) -> std::result::Result<(), ConfigError> {
        let pyramid = |field: &str, s: &[u32]| -> std::result::Result<(), ConfigError> {
            if s.is_empty() {
                return Err(ConfigError::new(
                    field,
                    "empty: no pyramid level to align on (coarse to fine, e.g. [4, 2, 1])",
                ));
            }
            if s.contains(&0) || s.windows(2).any(|w| w[0] <= w[1]) {
                return Err(ConfigError::new(
                    field,
                    format!("{s:?}: strides must be positive and decreasing, coarse to fine"),
                ));
            }
            Ok(())
        };
        pyramid("strides", &self.strides)?;
        if let Some(s) = &self.strides_rgbd {
            pyramid("strides_rgbd", s)?;
        }
        self.align.validate().map_err(|e| e.under("align"))?;
        if !(self.point_voxel_fraction.is_finite() && self.point_voxel_fraction > 0.0) {
            return Err(ConfigError::new(
                "point_voxel_fraction",
                format!("{}: must be a finite number > 0", self.point_voxel_fraction),
            ));
        }
        if self.texture_downsample == 0 {
            return Err(ConfigError::new("texture_downsample", "0: must be 1 or more"));
        }
        if !(self.velocity_factor.is_finite() && self.velocity_factor >= 0.0) {
            return Err(ConfigError::new(
                "velocity_factor",
                format!("{}: must be a finite number ≥ 0", self.velocity_factor),
            ));
        }
        if let Some(c) = &self.cache {
            for (f, v) in [
                ("cache.max_translation", c.max_translation),
                ("cache.max_rotation", c.max_rotation),
                ("cache.depth_max_translation", c.depth_max_translation),
                ("cache.depth_max_rotation", c.depth_max_rotation),
            ] {
                if !(v.is_finite() && v >= 0.0) {
                    return Err(ConfigError::new(f, format!("{v}: must be a finite number ≥ 0")));
                }
            }
            if c.capacity == 0 {
                return Err(ConfigError::new(
                    "cache.capacity",
                    "0: a cache of no view (null switches the cache off)",
                ));
            }
        }
        let g = &self.gradient;
        for (f, v) in [
            ("gradient.sigma_pre", g.sigma_pre),
            ("gradient.sigma_window", g.sigma_window),
            ("gradient.contrast_floor", g.contrast_floor),
        ] {
            if let Some(v) = v {
                if !(v.is_finite() && v >= 0.0) {
                    return Err(ConfigError::new(f, format!("{v}: must be a finite number ≥ 0")));
                }
            }
        }
        if self.reference == ReferenceSource::StaticKeyframe && self.keyframes_subdir.is_empty() {
            return Err(ConfigError::new("keyframes_subdir", "empty: no keyframe folder"));
        }
        Ok(())
    }
}

impl Default for PixTrackConfig {
    fn default() -> Self {
        PixTrackConfig {
            template: Template::Nerf,
            nerf_scale: NerfScale::default(),
            assets: PathBuf::from("work/objects"),
            // a tracked frame moves little from the previous one: the prior on the frame's motion
            align: AlignConfig {
                motion_prior: Some(tracker::align::config::MotionPrior::per_frame()),
                ..AlignConfig::default()
            },
            cache: Some(CacheConfig::default()),
            features: Features::Gradient,
            learned_model: None,
            strides: default_strides(),
            strides_rgbd: Some(vec![8, 4, 2, 1]),
            velocity_factor: 0.0,
            gradient: GradientOverrides::default(),
            point_voxel_fraction: 1.0 / 50.0,
            texture_downsample: 4,
            reference: ReferenceSource::Render,
            keyframes_subdir: default_keyframes_subdir(),
            occluder_runs: Vec::new(),
            device: Device::Cpu,
            adapter: None,
        }
    }
}

/// The method over the models of a YCB root.
pub struct PixTrackMethod {
    /// `models/` of the YCB root.
    pub models_dir: PathBuf,
    /// `model_frames.json` (G→Y offsets, diameters).
    pub frames: ModelFrames,
    /// Settings.
    pub cfg: PixTrackConfig,
    /// NeRF grids and points already loaded, one per object for the whole run.
    loaded: std::sync::Mutex<std::collections::BTreeMap<String, LoadedNerf>>,
    /// Occluder runs already loaded, per mode and list of runs.
    occluders: std::sync::Mutex<std::collections::BTreeMap<(Mode, Vec<PathBuf>), Arc<Occluders>>>,
    /// The device of [`PixTrackConfig::device`] `gpu`.
    accelerator: Option<Arc<dyn Accelerator>>,
}

/// An object's baked grid, its surface points (as trained) and its calibrated scale ([`NerfScale`]).
type LoadedNerf = (&'static tracker::nerf::BakedGrid, Vec<Point3<f64>>, f64);

impl PixTrackMethod {
    /// The method over `models_dir` (points.xyz, meshes) with `frames` (model_frames.json) and `cfg`.
    pub fn new(models_dir: PathBuf, frames: ModelFrames, cfg: PixTrackConfig) -> Self {
        PixTrackMethod {
            models_dir,
            frames,
            cfg,
            loaded: Default::default(),
            occluders: Default::default(),
            accelerator: None,
        }
    }

    /// This method with `accel` running the stages of configurations whose `device` is `gpu`.
    pub fn with_accelerator(mut self, accel: Option<Arc<dyn Accelerator>>) -> Self {
        self.accelerator = accel;
        self
    }

    /// The accelerator `cfg.device` asks for: `None` on the CPU, an error when `gpu` has none.
    fn device_for(&self, cfg: &PixTrackConfig) -> Result<Option<&dyn Accelerator>> {
        match (cfg.device, &self.accelerator) {
            (Device::Cpu, _) => Ok(None),
            (Device::Gpu, Some(a)) => Ok(Some(a.as_ref())),
            (Device::Gpu, None) => Err(HarnessError::Config(
                "device gpu: no GPU accelerator was opened for this method (pass --device gpu to the command, in a \
                 build with the gpu feature)"
                    .into(),
            )),
        }
    }

    /// The occluder runs of `cfg` in `mode`, loaded once.
    fn occluders(&self, cfg: &PixTrackConfig, mode: Mode) -> Result<Arc<Occluders>> {
        let mut loaded = self
            .occluders
            .lock()
            .map_err(|_| HarnessError::Config("occluder cache poisoned".into()))?;
        let key = (mode, cfg.occluder_runs.clone());
        if let Some(o) = loaded.get(&key) {
            return Ok(o.clone());
        }
        // An occluder whose mesh cannot be put in frame Y by a translation is drawn by its NeRF asset.
        let fallback = |object: &str| -> Result<Box<dyn ReferenceRenderer>> {
            let (grid, points, _) = self.nerf(object).map_err(|e| {
                HarnessError::Config(format!(
                    "occluder {object}: its YCB mesh is not usable in frame Y (model_frames.json), so its NeRF asset \
                     draws it: {e}"
                ))
            })?;
            Ok(Box::new(BakedGridRenderer::new(grid, &points, 4)))
        };
        let o = Arc::new(Occluders::load(
            &cfg.occluder_runs,
            mode,
            &self.models_dir,
            &self.frames,
            &fallback,
        )?);
        loaded.insert(key, o.clone());
        Ok(o)
    }

    fn nerf(&self, object: &str) -> Result<LoadedNerf> {
        let mut loaded = self
            .loaded
            .lock()
            .map_err(|_| HarnessError::Config("asset cache poisoned".into()))?;
        if let Some(l) = loaded.get(object) {
            return Ok(l.clone());
        }
        let dir = self.cfg.assets.join(object);
        let asset = ObjectAsset::load(&dir).map_err(|e| {
            HarnessError::Config(format!(
                "{e} (build it with `make nerf OBJ={object}`, or use --template mesh)"
            ))
        })?;
        if asset.manifest.object != object {
            return Err(HarnessError::Config(format!(
                "{}: field `object`: the asset is of {}, not of {object} (an asset copied from another object's \
                 folder?)",
                dir.join("manifest.json").display(),
                asset.manifest.object
            )));
        }
        // checked at load: finite, 0.5–2
        let scale = asset.manifest.scale;
        if self.cfg.nerf_scale != NerfScale::Off && asset.manifest.eval.get("calibration").is_none() {
            tracing::warn!(
                "{}: no calibration record (`eval.calibration`), so its scale {scale} is used as it is (an \
                 uncalibrated NeRF puts the object up to 0.1 % of its distance too near in RGB); calibrate it with \
                 `make nerf-calib OBJ={object}`",
                dir.join("manifest.json").display()
            );
        }
        let points = asset.points.points_f64();
        // kept for the whole run: one grid per object, shared by its tracks
        let grid: &'static tracker::nerf::BakedGrid = Box::leak(Box::new(asset.baked));
        loaded.insert(object.to_string(), (grid, points.clone(), scale));
        Ok((grid, points, scale))
    }
}

/// Per-track state.
pub struct PixTrack {
    renderer: Arc<dyn ReferenceRenderer>,
    cached: Option<Arc<CachedRenderer<TemplateRenderer>>>,
    points: Vec<Point3<f64>>,
    extractor: Box<dyn FeatureExtractor>,
    align: AlignConfig,
    pose: Pose,
    /// The estimate of the frame before `pose` (none after a reset or a failed refinement).
    previous: Option<Pose>,
    /// [`PixTrackConfig::velocity_factor`].
    velocity_factor: f64,
    mode: Mode,
    /// Static keyframes: query features over the points' footprint at the previous estimate grown by this many
    /// pixels (the reference's crop lies in the keyframe's image, so `query_roi_margin` cannot place it).
    roi_from_pose: Option<u32>,
    /// Other objects' estimates ([`PixTrackConfig::occluder_runs`]) and this tracker's object, whose own rows
    /// there are left out.
    occluders: Option<(Arc<Occluders>, String)>,
    /// The refinement report of the last step (`None` before the first, or when its refinement returned an error).
    last_report: Option<RefineReport>,
}

/// The ablations of `make ablations`, each one switch of [`PixTrackConfig`] in the one tracker loop.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Ablation {
    /// Depth "used like another feature": no ∂z/∂ξ term, compared with the reference's rendered depth.
    DepthJacobianOff,
    /// No occlusion mask (sensor depth nearer than the reference no longer zeroes a point's weight).
    NoOcclusion,
    /// No reference cache: render at every frame.
    NoCache,
    /// Raw-colour features instead of the gradient descriptor.
    RgbFeatures,
    /// No robust cost: plain least squares on the feature residuals.
    NoRobust,
    /// The textured mesh as the template instead of the NeRF.
    MeshTemplate,
    /// The nearest static training view as the reference instead of the render at the previous pose (PixLoc
    /// as-is; the paper's central claim). No cache (the keyframes are the cache) and no compositing (the frame's
    /// pixels at the keyframe's image coordinates are not what lies behind the object there).
    StaticKeyframe,
    /// No motion prior (`AlignConfig::motion_prior = None`): what a frame does not observe (the distance along the
    /// viewing ray in RGB, the rotation of a nearly symmetric object) is left to a flat or biased cost.
    NoMotionPrior,
    /// No shading transfer in RGB (`AlignConfig::shading = None`): the albedo template meets the frame's shading
    /// unchanged.
    NoShading,
}

impl Ablation {
    /// Every ablation.
    pub const ALL: [Ablation; 9] = [
        Ablation::DepthJacobianOff,
        Ablation::NoOcclusion,
        Ablation::NoCache,
        Ablation::RgbFeatures,
        Ablation::NoRobust,
        Ablation::MeshTemplate,
        Ablation::StaticKeyframe,
        Ablation::NoMotionPrior,
        Ablation::NoShading,
    ];

    /// The kebab-case name (also the suffix of the method name in the records: `pixtrack+no-cache`).
    pub fn name(self) -> &'static str {
        match self {
            Ablation::DepthJacobianOff => "depth-jacobian-off",
            Ablation::NoOcclusion => "no-occlusion",
            Ablation::NoCache => "no-cache",
            Ablation::RgbFeatures => "rgb-features",
            Ablation::NoRobust => "no-robust",
            Ablation::MeshTemplate => "mesh-template",
            Ablation::StaticKeyframe => "static-keyframe",
            Ablation::NoMotionPrior => "no-motion-prior",
            Ablation::NoShading => "no-shading",
        }
    }

    /// Parses [`Ablation::name`].
    pub fn parse(s: &str) -> Option<Ablation> {
        Ablation::ALL.into_iter().find(|a| a.name() == s)
    }

    /// Applies the switch.
    pub fn apply(self, cfg: &mut PixTrackConfig) {
        match self {
            Ablation::DepthJacobianOff => cfg.align.depth.depth_jacobian = false,
            Ablation::NoOcclusion => cfg.align.masks.occlusion = false,
            Ablation::NoCache => cfg.cache = None,
            Ablation::RgbFeatures => cfg.features = Features::Rgb,
            // Barron α = 0 weight 1/(1 + x/2c²) → 1 as c → ∞: least squares
            Ablation::NoRobust => cfg.align.feature_robust_scale = 1e9,
            Ablation::MeshTemplate => cfg.template = Template::Mesh,
            Ablation::StaticKeyframe => {
                cfg.reference = ReferenceSource::StaticKeyframe;
                cfg.cache = None;
                cfg.align.composite_background = false;
            }
            Ablation::NoMotionPrior => cfg.align.motion_prior = None,
            Ablation::NoShading => cfg.align.shading = None,
        }
    }
}

/// The renderer of either template.
pub enum TemplateRenderer {
    /// Baked NeRF grid (loaded once per object and kept for the whole run).
    Nerf(BakedGridRenderer<'static>),
    /// Textured mesh.
    Mesh(MeshRenderer),
    /// The nearest static keyframe (no rendering).
    Keyframes(KeyframeRenderer),
    /// A renderer on an [`Accelerator`] (the baked NeRF grid on the GPU).
    Device(Box<dyn ReferenceRenderer>),
}

impl ReferenceRenderer for TemplateRenderer {
    fn render(&self, k: &geometry::Intrinsics, t_cam_obj: &Pose) -> std::result::Result<ReferenceView, RenderError> {
        match self {
            TemplateRenderer::Nerf(r) => r.render(k, t_cam_obj),
            TemplateRenderer::Mesh(r) => r.render(k, t_cam_obj),
            TemplateRenderer::Keyframes(r) => r.render(k, t_cam_obj),
            TemplateRenderer::Device(r) => r.render(k, t_cam_obj),
        }
    }
}

/// An 8-bit RGB image as a 3-channel map in [0, 1].
pub fn rgb_map(img: &image::RgbImage) -> ChannelMap {
    let (w, h) = img.dimensions();
    let data = img.as_raw().iter().map(|v| *v as f32 / 255.0).collect();
    ChannelMap::from_vec(w as usize, h as usize, 3, data).expect("RgbImage has w·h·3 bytes")
}

fn downsample(img: &image::RgbImage, f: u32) -> ChannelMap {
    let full = rgb_map(img);
    if f <= 1 {
        return full;
    }
    let (w, h) = (full.width / f as usize, full.height / f as usize);
    let mut out = ChannelMap::zeros(w.max(1), h.max(1), 3);
    let n = (f * f) as f32;
    for y in 0..out.height {
        for x in 0..out.width {
            let mut acc = [0.0f32; 3];
            for dy in 0..f as usize {
                for dx in 0..f as usize {
                    let p = full.pixel(x * f as usize + dx, y * f as usize + dy);
                    for c in 0..3 {
                        acc[c] += p[c];
                    }
                }
            }
            out.pixel_mut(x, y).iter_mut().zip(acc).for_each(|(o, a)| *o = a / n);
        }
    }
    out
}

impl Method for PixTrackMethod {
    type Tracker = PixTrack;

    fn tracker(&self, object: &str, mode: Mode) -> Result<PixTrack> {
        self.tracker_with(object, mode, &self.cfg)
    }

    fn model(&self, object: &str) -> Result<(Vec<Point3<f64>>, f64)> {
        let m = load_object_model(&self.models_dir, object, Some(&self.frames), 0)?;
        Ok((m.points, m.diameter_m))
    }
}

impl PixTrackMethod {
    /// A tracker of `object` configured by `cfg` instead of the method's own settings (the assets loaded so far
    /// are reused): lets a benchmark compare settings without loading each NeRF again.
    pub fn tracker_with(&self, object: &str, mode: Mode, cfg: &PixTrackConfig) -> Result<PixTrack> {
        cfg.validate()
            .map_err(|e| HarnessError::Config(format!("the pixtrack method's configuration: {e}")))?;
        // a device asked for and not there is said first, before any asset is read
        self.device_for(cfg)?;
        if cfg.reference == ReferenceSource::StaticKeyframe {
            let dir = cfg.assets.join(object).join(&cfg.keyframes_subdir);
            let kf = KeyframeRenderer::load(&dir, 8)?;
            let diameter = self.frames.get(object)?.bop_diameter_mm / 1000.0;
            let points = kf.points(diameter * cfg.point_voxel_fraction, 2);
            let extractor = extractor_for(cfg, mode, self.device_for(cfg)?)?;
            return Ok(PixTrack::with_extractor(
                TemplateRenderer::Keyframes(kf),
                points,
                cfg,
                mode,
                extractor,
            ));
        }
        let (inner, points) = self.template(object, cfg, mode)?;
        let extractor = extractor_for(cfg, mode, self.device_for(cfg)?)?;
        let mut t = PixTrack::with_extractor(inner, points, cfg, mode, extractor);
        if !cfg.occluder_runs.is_empty() {
            t.occluders = Some((self.occluders(cfg, mode)?, object.to_string()));
        }
        Ok(t)
    }

    /// The template renderer of `object` under `cfg.template` for tracking in `mode`, with its alignment points
    /// (object frame): the NeRF asset's points for the NeRF (its picture at the asset's calibrated scale where
    /// `cfg.nerf_scale` applies in `mode`), one mesh vertex per voxel of `cfg.point_voxel_fraction` of the
    /// diameter for the mesh.
    pub fn template(
        &self,
        object: &str,
        cfg: &PixTrackConfig,
        mode: Mode,
    ) -> Result<(TemplateRenderer, Vec<Point3<f64>>)> {
        Ok(match cfg.template {
            Template::Nerf => {
                let (grid, points, scale) = self.nerf(object)?;
                let scale = if cfg.nerf_scale.applies(mode) { scale } else { 1.0 };
                let cpu = BakedGridRenderer::new(grid, &points, 8).with_scale(scale);
                let renderer = match self.device_for(cfg)? {
                    Some(d) => TemplateRenderer::Device(
                        d.baked_renderer(&cpu)
                            .map_err(|e| HarnessError::Config(format!("device gpu, {object}: {e}")))?,
                    ),
                    None => TemplateRenderer::Nerf(cpu),
                };
                (renderer, points)
            }
            Template::Mesh => {
                let mesh = load_mesh_y(&self.models_dir, object, &self.frames)?;
                let texture = match &mesh.texture {
                    Some(p) => Some(downsample(&datasets::image_io::read_color(p)?, cfg.texture_downsample)),
                    None => None,
                };
                let renderer = mesh_renderer(&mesh, mesh.uvs.clone(), texture, 8);
                let diameter = self.frames.get(object)?.bop_diameter_mm / 1000.0;
                let points = renderer.surface_points(diameter * cfg.point_voxel_fraction);
                (TemplateRenderer::Mesh(renderer), points)
            }
        })
    }
}

/// A renderer of `mesh` (its positions in metres) with per-vertex `uvs` and `texture` (none: untextured grey),
/// its crops grown by `margin` pixels.
pub(crate) fn mesh_renderer(
    mesh: &datasets::models::Mesh,
    uvs: Vec<[f32; 2]>,
    texture: Option<ChannelMap>,
    margin: u32,
) -> MeshRenderer {
    MeshRenderer {
        positions: mesh
            .positions
            .iter()
            .map(|p| Point3::new(p.x as f64, p.y as f64, p.z as f64))
            .collect(),
        uvs,
        triangles: mesh.triangles.clone(),
        texture,
        margin,
    }
}

impl PixTrack {
    /// A tracker rendering `template`, aligning at `points` (object frame), configured by `cfg` for `mode`.
    /// Its stages run on the CPU, whatever `cfg.device` says ([`PixTrackMethod::tracker_with`] puts them on the
    /// device). Panics where the learned features cannot be loaded (use [`extractor_for`] and
    /// [`PixTrack::with_extractor`] to handle that).
    pub fn new(template: TemplateRenderer, points: Vec<Point3<f64>>, cfg: &PixTrackConfig, mode: Mode) -> Self {
        let extractor = extractor_for(cfg, mode, None).unwrap_or_else(|e| panic!("{e}"));
        Self::with_extractor(template, points, cfg, mode, extractor)
    }

    /// [`PixTrack::new`] with `extractor` as its feature extractor.
    pub fn with_extractor(
        template: TemplateRenderer,
        points: Vec<Point3<f64>>,
        cfg: &PixTrackConfig,
        mode: Mode,
        extractor: Box<dyn FeatureExtractor>,
    ) -> Self {
        let renderer_kind = matches!(template, TemplateRenderer::Keyframes(_));
        let strides = cfg.strides_for(mode).to_vec();
        let (renderer, cached): (Arc<dyn ReferenceRenderer>, _) = match &cfg.cache {
            Some(c) => {
                let cr = Arc::new(CachedRenderer::new(template, c.for_depth(mode == Mode::Rgbd)));
                (cr.clone() as Arc<dyn ReferenceRenderer>, Some(cr))
            }
            None => (Arc::new(template) as Arc<dyn ReferenceRenderer>, None),
        };
        let mut align = cfg.align.clone();
        if mode == Mode::Rgb {
            align.depth.enabled = false;
        }
        align.query_roi_margin = roi_margin_for(align.query_roi_margin, &strides);
        let roi_from_pose = match renderer_kind {
            true => align.query_roi_margin.take(),
            false => None,
        };
        PixTrack {
            renderer,
            cached,
            points,
            extractor,
            align,
            pose: Pose::identity(),
            previous: None,
            velocity_factor: cfg.velocity_factor,
            mode,
            roi_from_pose,
            occluders: None,
            last_report: None,
        }
    }
}

/// The feature extractor of `cfg` in `mode`: the gradient descriptor on `device` when given, else on the CPU; the
/// learned one loads its model (and ONNX Runtime, once per process) here, and says why it cannot.
pub fn extractor_for(
    cfg: &PixTrackConfig,
    mode: Mode,
    device: Option<&dyn Accelerator>,
) -> Result<Box<dyn FeatureExtractor>> {
    let strides = cfg.strides_for(mode).to_vec();
    Ok(match (cfg.features, device) {
        (Features::Gradient, Some(d)) => d
            .gradient_extractor(&cfg.gradient.config(strides))
            .map_err(|e| HarnessError::Config(format!("device gpu: {e}")))?,
        (Features::Gradient, None) => Box::new(GradientExtractor::new(cfg.gradient.config(strides))),
        (Features::Rgb, _) => Box::new(RgbExtractor::new(strides)),
        (Features::Learned, _) => Box::new(
            LearnedExtractor::load(LearnedConfig {
                model: cfg
                    .learned_model
                    .clone()
                    .unwrap_or_else(|| PathBuf::from(tracker::features::learned::DEFAULT_MODEL)),
                strides,
                ..LearnedConfig::default()
            })
            .map_err(|e| HarnessError::Config(e.to_string()))?,
        ),
    })
}

impl PixTrack {
    /// The refinement report of the last [`TrackStep::step`]: per pass and level, iterations, costs and
    /// terminations (`None` before the first step, or when that step's refinement returned an error).
    pub fn last_report(&self) -> Option<&RefineReport> {
        self.last_report.as_ref()
    }

    /// The reference renderer (the reference cache in front of the template when the cache is on).
    pub fn renderer(&self) -> &dyn ReferenceRenderer {
        self.renderer.as_ref()
    }

    /// The frame as the optimiser sees it (features are extracted per object inside `refine`, over the reference
    /// crop + `query_roi_margin`, unless that is off).
    pub fn query(&self, frame: &Frame) -> QueryFrame {
        let rgb = rgb_map(&frame.color);
        let depth = match (self.mode, &frame.depth) {
            (Mode::Rgbd, Some(d)) => ChannelMap::from_vec(d.width as usize, d.height as usize, 1, d.data.clone()),
            _ => None,
        };
        if let Some(m) = self.roi_from_pose {
            let q = QueryFrame::without_features(rgb, depth, frame.intrinsics);
            match footprint(&frame.intrinsics, &self.pose, &self.points, m) {
                Some(roi) => q.with_roi(self.extractor.as_ref(), roi),
                None => QueryFrame::new(
                    &q.rgb,
                    q.depth.as_deref().cloned(),
                    frame.intrinsics,
                    self.extractor.as_ref(),
                ),
            }
        } else if self.align.query_roi_margin.is_some() {
            QueryFrame::without_features(rgb, depth, frame.intrinsics)
        } else {
            QueryFrame::new(&rgb, depth, frame.intrinsics, self.extractor.as_ref())
        }
    }

    /// One refinement of `init` against `query`, with the full report (`pixtrack refine`, basin studies).
    pub fn refine_from(&self, query: &QueryFrame, init: &Pose) -> std::result::Result<RefineReport, RefineError> {
        refine(
            self.renderer.as_ref(),
            &self.points,
            self.extractor.as_ref(),
            query,
            init,
            &self.align,
        )
    }
}

/// The bounding box `[x0, y0, width, height]` of `points` projected at `t_cam_obj`, grown by `margin` pixels and
/// clipped to the image; `None` when no point projects into it.
fn footprint(k: &geometry::Intrinsics, t_cam_obj: &Pose, points: &[Point3<f64>], margin: u32) -> Option<[u32; 4]> {
    let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    for p in points {
        let c = t_cam_obj * p;
        if c.z <= 1e-6 {
            continue;
        }
        let (u, v) = (k.fx * c.x / c.z + k.cx, k.fy * c.y / c.z + k.cy);
        lo = [lo[0].min(u), lo[1].min(v)];
        hi = [hi[0].max(u), hi[1].max(v)];
    }
    let (w, h) = (k.width as f64, k.height as f64);
    let m = margin as f64;
    let (x0, y0) = ((lo[0] - m).max(0.0), (lo[1] - m).max(0.0));
    let (x1, y1) = ((hi[0] + m).min(w - 1.0), (hi[1] + m).min(h - 1.0));
    (x1 > x0 && y1 > y0).then(|| [x0 as u32, y0 as u32, (x1 - x0) as u32 + 1, (y1 - y0) as u32 + 1])
}

impl PixTrack {
    /// The optimizer's cost per level at each of `poses` against the reference rendered at `reference_pose`
    /// (diagnosis: e.g. poses along the viewing ray through the ground truth).
    pub fn cost_profile(
        &self,
        query: &QueryFrame,
        reference_pose: &Pose,
        poses: &[Pose],
    ) -> std::result::Result<Vec<Vec<tracker::align::profile::LevelCost>>, RenderError> {
        tracker::align::profile::cost_profile(
            self.renderer.as_ref(),
            &self.points,
            self.extractor.as_ref(),
            query,
            reference_pose,
            poses,
            &self.align,
        )
    }
}

/// `current` moved on by `factor` times the motion from `previous` to `current` (camera frame): rotation by
/// `factor` times the rotation vector of `Δ = current·previous⁻¹`, translation by `factor` times its translation.
pub fn predict(previous: &Pose, current: &Pose, factor: f64) -> Pose {
    let delta = current * previous.inverse();
    let r = nalgebra::Rotation3::from_scaled_axis(delta.rotation.scaled_axis() * factor);
    let step = Pose::from_parts(nalgebra::Translation3::from(delta.translation.vector * factor), r);
    step * current
}

impl TrackStep<Frame> for PixTrack {
    fn reset(&mut self, t_cam_obj: &Pose) {
        self.pose = *t_cam_obj;
        self.previous = None;
    }

    fn step(&mut self, frame: &Frame) -> crate::Result<(Pose, StepInfo)> {
        let t0 = std::time::Instant::now();
        let mut query = self.query(frame);
        let mut ms_occluders = 0.0;
        if let Some((occ, object)) = &self.occluders {
            let t = std::time::Instant::now();
            query = query.with_occluder_depth(occ.depth(&frame.video, frame.frame, &frame.intrinsics, object));
            ms_occluders = t.elapsed().as_secs_f64() * 1000.0;
        }
        let misses_before = self.cached.as_ref().map(|c| c.stats().misses);
        let mut info = StepInfo {
            ms_features: query.extract_seconds * 1000.0,
            ms_query_features: query.extract_seconds * 1000.0,
            ..Default::default()
        };
        let start = match self.previous {
            Some(prev) if self.velocity_factor > 0.0 => predict(&prev, &self.pose, self.velocity_factor),
            _ => self.pose,
        };
        match self.refine_from(&query, &start) {
            Ok(rep) => {
                info.failure = refine_failure(&rep);
                if info.failure.is_some() {
                    self.previous = None;
                } else {
                    self.previous = Some(self.pose);
                    self.pose = rep.pose;
                }
                info.iterations = rep
                    .passes
                    .iter()
                    .map(|p| p.levels.iter().map(|l| l.iterations as u32).sum::<u32>())
                    .sum();
                info.ms_render = rep.render_seconds * 1000.0 + ms_occluders;
                info.ms_ref_features = rep.reference_features_seconds * 1000.0;
                info.ms_query_features += rep.query_features_seconds * 1000.0;
                // wall time of the preparation (reference and query features overlap)
                info.ms_features = rep.prepare_seconds * 1000.0 + query.extract_seconds * 1000.0;
                info.ms_optimize = rep.align_seconds * 1000.0;
                self.last_report = Some(rep);
            }
            Err(e) => {
                info.failure = Some(format!("refine: {e}"));
                self.previous = None;
                self.last_report = None;
            }
        }
        if let Some(why) = &info.failure {
            tracing::warn!(
                "video {} frame {}: {why}; the frame is failed and the tracker keeps its previous pose",
                frame.video,
                frame.frame
            );
        }
        // a hit: this frame rendered nothing (every pass was served from the cache)
        info.cache_hit = misses_before.is_some_and(|m| self.cached.as_ref().is_some_and(|c| c.stats().misses == m));
        info.ms_total = t0.elapsed().as_secs_f64() * 1000.0;
        Ok((self.pose, info))
    }
}

/// Why a refinement that returned did not refine: no level of any pass ran an iteration on enough valid points
/// (each level was skipped for too few points, failed its solve, or had no iteration). `None` when one did.
pub fn refine_failure(rep: &RefineReport) -> Option<String> {
    let levels = rep.passes.iter().flat_map(|p| p.levels.iter());
    let ran = levels
        .clone()
        .any(|l| l.iterations > 0 && !matches!(l.termination, Termination::TooFewPoints | Termination::SolverFailed));
    if ran {
        return None;
    }
    let mut why: Vec<String> = levels
        .map(|l| match l.termination {
            Termination::TooFewPoints => format!("stride {}: {} valid points", l.stride, l.points),
            Termination::SolverFailed => format!("stride {}: the solve failed", l.stride),
            _ => format!("stride {}: no iteration", l.stride),
        })
        .collect();
    why.dedup();
    Some(if why.is_empty() {
        "refine: no pyramid level to run".to_string()
    } else {
        format!("refine: no level ran ({})", why.join(", "))
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::protocol::ProtocolConfig;
    use crate::records::read_records;
    use crate::run::{run_eval, EvalConfig, Quiet, TrackJob};

    #[test]
    fn every_ablation_parses_back_and_changes_the_config() {
        for a in Ablation::ALL {
            assert_eq!(Ablation::parse(a.name()), Some(a));
            let mut cfg = PixTrackConfig::default();
            a.apply(&mut cfg);
            assert_ne!(
                serde_json::to_value(&cfg).unwrap(),
                serde_json::to_value(PixTrackConfig::default()).unwrap(),
                "{} changes nothing",
                a.name()
            );
        }
        let mut cfg = PixTrackConfig::default();
        Ablation::NoMotionPrior.apply(&mut cfg);
        assert!(cfg.align.motion_prior.is_none());
        assert!(cfg.align.shading.is_some());
        Ablation::NoShading.apply(&mut cfg);
        assert!(cfg.align.shading.is_none());
        assert!(Ablation::parse("no-such-ablation").is_none());
    }

    #[test]
    fn the_device_is_recorded_and_configs_without_it_read_as_the_cpu() {
        let cpu = serde_json::to_value(PixTrackConfig::default()).unwrap();
        assert_eq!(cpu["device"], "cpu");
        assert!(cpu.get("adapter").is_none(), "no adapter line on the CPU");
        let mut old = cpu.clone();
        old.as_object_mut().unwrap().remove("device");
        let back: PixTrackConfig = serde_json::from_value(old).unwrap();
        assert_eq!(back.device, Device::Cpu);
        let gpu = PixTrackConfig {
            device: Device::Gpu,
            adapter: Some("llvmpipe (Vulkan, software (CPU))".into()),
            ..Default::default()
        };
        let v = serde_json::to_value(&gpu).unwrap();
        assert_eq!(
            (v["device"].as_str(), v["adapter"].as_str()),
            (Some("gpu"), gpu.adapter.as_deref())
        );
        // a gpu configuration without an accelerator is refused with a message, not run on the CPU
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join("model_frames.json"), "{}").unwrap();
        let frames = ModelFrames::load(&dir.path().join("model_frames.json")).unwrap();
        let m = PixTrackMethod::new(dir.path().to_path_buf(), frames, gpu);
        let err = m
            .tracker("006_mustard_bottle", Mode::Rgbd)
            .err()
            .expect("refused")
            .to_string();
        assert!(err.contains("device gpu"), "{err}");
    }

    #[test]
    fn roi_margin_covers_the_coarsest_level() {
        // The default pyramid keeps the measured 48 px; a stride-8 level needs twice that; off stays off.
        assert_eq!(roi_margin_for(Some(48), &[4, 2, 1]), Some(48));
        assert_eq!(roi_margin_for(Some(48), &[8, 4, 2, 1]), Some(96));
        assert_eq!(roi_margin_for(Some(200), &[8, 4, 2, 1]), Some(200));
        assert_eq!(roi_margin_for(None, &[8, 4, 2, 1]), None);
    }

    #[test]
    fn gradient_overrides_change_only_what_they_set() {
        let d = GradientConfig::default();
        let c = GradientOverrides::default().config(vec![2, 1]);
        assert_eq!(
            (c.strides.clone(), c.sigma_pre, c.sigma_window, c.contrast_floor),
            (vec![2, 1], d.sigma_pre, d.sigma_window, d.contrast_floor)
        );
        let o: GradientOverrides = serde_json::from_str(r#"{"sigma_pre": 1.5}"#).unwrap();
        let c = o.config(vec![4, 2, 1]);
        assert_eq!((c.sigma_pre, c.sigma_window), (1.5, d.sigma_window));
        assert!(serde_json::from_str::<GradientOverrides>(r#"{"sigma": 1.5}"#).is_err());
    }

    #[test]
    fn prediction_extrapolates_a_constant_motion_and_factor_zero_keeps_the_pose() {
        let step = Pose::from_parts(
            nalgebra::Translation3::new(0.004, -0.002, 0.01),
            nalgebra::Rotation3::from_scaled_axis(nalgebra::Vector3::new(0.01, -0.02, 0.005)),
        );
        let t0 = Pose::from_parts(
            nalgebra::Translation3::new(0.1, 0.05, 0.8),
            nalgebra::Rotation3::from_euler_angles(0.3, -0.2, 1.0),
        );
        let (t1, t2) = (step * t0, step * step * t0);
        let p = predict(&t0, &t1, 1.0);
        assert!((p.translation.vector - t2.translation.vector).norm() < 1e-12);
        assert!(p.rotation.rotation_to(&t2.rotation).angle() < 1e-12);
        let same = predict(&t0, &t1, 0.0);
        assert!((same.translation.vector - t1.translation.vector).norm() < 1e-12);
        assert!(same.rotation.rotation_to(&t1.rotation).angle() < 1e-12);
        let half = predict(&t0, &t1, 0.5);
        let moved = (half.translation.vector - t1.translation.vector).norm();
        let full = (t2.translation.vector - t1.translation.vector).norm();
        assert!(
            moved > 0.3 * full && moved < 0.7 * full,
            "half a step moved {moved} of {full}"
        );
    }

    #[test]
    fn configs_written_before_the_strides_field_read_with_the_default_pyramid() {
        let mut v = serde_json::to_value(PixTrackConfig::default()).unwrap();
        assert_eq!(v["strides"], serde_json::json!([4, 2, 1]));
        v.as_object_mut().unwrap().remove("strides");
        let back: PixTrackConfig = serde_json::from_value(v.clone()).unwrap();
        assert_eq!(back.strides, vec![4, 2, 1]);
        // Before `strides_rgbd`, one pyramid served both modes.
        assert_eq!(v["strides_rgbd"], serde_json::json!([8, 4, 2, 1]));
        v.as_object_mut().unwrap().remove("strides_rgbd");
        let old: PixTrackConfig = serde_json::from_value(v).unwrap();
        assert_eq!(old.strides_for(Mode::Rgbd), &[4, 2, 1]);
        assert_eq!(PixTrackConfig::default().strides_for(Mode::Rgbd), &[8, 4, 2, 1]);
        assert_eq!(PixTrackConfig::default().strides_for(Mode::Rgb), &[4, 2, 1]);
    }

    #[test]
    fn tracks_the_real_mug_through_the_real_frames_in_both_modes() {
        let Ok(root) = datasets::root::YcbRoot::discover(None) else {
            eprintln!("SKIP: no YCB data");
            return;
        };
        let method = PixTrackMethod::new(
            root.models_dir(),
            root.model_frames().unwrap(),
            PixTrackConfig {
                template: Template::Mesh,
                ..Default::default()
            },
        );
        let dir = tempfile::tempdir().unwrap();
        for mode in [Mode::Rgb, Mode::Rgbd] {
            let cfg = EvalConfig {
                dataset: root.path.clone(),
                jobs: vec![TrackJob {
                    video: "0000".into(),
                    object: "025_mug".into(),
                }],
                mode,
                protocol: ProtocolConfig::default(),
                frames: None,
                out_csv: dir.path().join(format!("{}.csv", mode.as_str())),
                method: "pixtrack".into(),
                resume: false,
            };
            assert_eq!(run_eval(&cfg, &method, &Quiet).unwrap(), 2);
            let rows = read_records(&cfg.out_csv).unwrap();
            assert!(rows.iter().all(|r| r.iterations > 0));
            // Sim-to-real on a real Kinect frame, RGB-D: within 5 % of the diameter (measured: 0.6 / 0.9 mm).
            // RGB alone drifts along the viewing ray on these real frames (measured 14 / 32 mm): a known
            // limitation recorded in the notes, not asserted here.
            if mode == Mode::Rgbd {
                let d = method.frames.get("025_mug").unwrap().bop_diameter_mm;
                for r in &rows {
                    assert!(
                        r.add_mm < 0.05 * d,
                        "{mode:?} frame {}: ADD {:.2} mm",
                        r.frame,
                        r.add_mm
                    );
                }
            }
        }
    }
}
