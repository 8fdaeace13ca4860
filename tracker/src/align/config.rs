//! Alignment configuration: plain structs with `Default`, units in the field docs. Every ablation is a switch here.

use serde::{Deserialize, Serialize};

/// Levenberg–Marquardt settings, shared by all pyramid levels.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LmConfig {
    /// Initial damping λ on the Hessian diagonal (dimensionless).
    pub lambda_init: f64,
    /// Damping divisor after an accepted step (λ ← λ / factor) and multiplier after a rejected one.
    pub lambda_factor: f64,
    /// Lower bound on λ.
    pub lambda_min: f64,
    /// Upper bound on λ: exceeding it ends the level with [`super::Termination::NoDecrease`].
    pub lambda_max: f64,
    /// Iteration cap per level, coarse to fine; the last entry is reused for further levels.
    pub max_iterations: Vec<usize>,
    /// Stop when an accepted step moves less than this, metres (translation part of ξ). 10 µm (and 1e-5 rad)
    /// instead of 1 µm / 1e-6 rad: measured on the twins (mustard 0050, drill 0050, frames 1–100, RGB and RGB-D,
    /// 2026-12-14) 15–25 % fewer LM iterations with median ADD within 0.01 mm and jitter within 0.01 mm / 0.01°;
    /// 3e-5 began to add rotation jitter (mustard RGB-D 0.91° → 1.12°).
    pub step_tol_translation: f64,
    /// Stop when an accepted step rotates less than this, radians (and the translation test holds).
    pub step_tol_rotation: f64,
    /// Multiplies both step tolerances on every level but the finest (dimensionless, ≥ 1; 1 = the same test
    /// everywhere). A coarse level only has to hand the next level a start inside its basin, so it need not
    /// settle to 10 µm: at 30 (0.3 mm and 3·10⁻⁴ rad, a tenth of a stride-4 pixel at 0.8 m) the bench clips take
    /// 20–40 % fewer LM iterations (cracker RGB-D 34 → 21) with the same median ADD and jitter, and the twin
    /// check and the real 2 cm / 5° rates of `make basin` stay within a trial or two (15 Dec, sixteenth session,
    /// `results/basin_notes.md`).
    pub coarse_step_tol_scale: f64,
    /// Stop when `max |g|` of the per-point mean cost gradient falls below this (cost units per metre/radian).
    pub gradient_tol: f64,
    /// Fewest valid points for a level to be optimised at all.
    pub min_points: usize,
}

impl Default for LmConfig {
    fn default() -> Self {
        LmConfig {
            lambda_init: 1e-2,
            lambda_factor: 10.0,
            lambda_min: 1e-6,
            lambda_max: 1e4,
            max_iterations: vec![30, 30, 30],
            step_tol_translation: 1e-5,
            step_tol_rotation: 1e-5,
            coarse_step_tol_scale: 30.0,
            gradient_tol: 1e-10,
            min_points: 12,
        }
    }
}

/// The RGB-D depth term (the paper's eq. 2 and 5).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DepthConfig {
    /// Use the depth residual when the frame has depth.
    pub enabled: bool,
    /// Depth residual unit σ_d, metres: the residual and its Jacobian are both divided by it, so that a depth error
    /// of σ_d costs like a feature residual of norm 1.
    pub sigma: f64,
    /// Relative weight λ_d of the depth term against the feature term at the finest level (dimensionless; 0
    /// switches it off there).
    pub weight: f64,
    /// λ_d at the coarser levels. The depth residual is always taken at full resolution, so at coarse levels it
    /// would otherwise dominate the coarse features whose basin we need (measured on the synthetic scene: λ_d = 1
    /// everywhere failed 15 % of 1 cm / 3° trials; 0.1 coarse with 0.3 finest passed all of them).
    pub coarse_weight: f64,
    /// Barron scale of the normalised depth residual `r/σ_d` (dimensionless). Default 0.5 (2.5 mm at the default
    /// σ_d, 2.5–4× the twins' calibrated sensor noise). At 1.0 (before 15 Dec, thirteenth session) a Cauchy
    /// residual of 7 mm pulled hardest and one of 20 mm still more than an inlier of 2 mm, and the heavy-tailed
    /// noise of grazing surfaces moved the heavily occluded cracker of twin 0054 by 0.68° (median over its 600
    /// RGB-D frames; 0.5: 0.15°, jitter over its three tracks 0.57 → 0.27 mm, the other tracks within 0.005 mm
    /// and 0.01°). Measured in `results/basin_notes.md`.
    pub robust_scale: f64,
    /// `true`: `r_d = D_q(p̂) − z` with `J_d = ∇D_q·∂p̂/∂ξ − ∂z/∂ξ` (eq. 5). `false` (the paper's ablation, depth
    /// "like another feature"): `r_d = D_q(p̂) − D_ref(p_ref)` with `J_d = ∇D_q·∂p̂/∂ξ`.
    pub depth_jacobian: bool,
    /// Sensor depth samples whose four bilinear neighbours span more than this (metres) sit on a depth
    /// discontinuity and are masked: their interpolated value and gradient describe no surface.
    pub max_discontinuity: f64,
    /// Where `∇D` of the depth Jacobian comes from: [`DepthGradient::Query`] (the sensor depth map at `p̂`, the
    /// paper's eq. 5 as written) or [`DepthGradient::Model`] (the object's own surface there: the depth gradient of
    /// the plane through the point with the normal the reference render gives it). Default `Model`, measured
    /// against `Query` (15 Dec notes in `results/basin_notes.md`): real 0050/000629 at 2 cm / 5° (NeRF, 30
    /// trials) cracker / mustard / drill 97 / 100 / 87 → 100 / 100 / 100 %, at 5 cm / 10° 60 / 50 / 27 → 77 / 77 /
    /// 43 %; the 600-frame twin tracks in RGB-D lower the jitter of all five objects by 6–39 % and the cracker's
    /// relocalisations 2 → 0; on noise-free twin depth the two give the same results.
    pub gradient: DepthGradient,
    /// Per-point weights of the depth residual from the sensor's axial noise ([`AxialNoise`]): a point whose
    /// surface the camera sees at incidence θ (reference render's normal against the viewing ray, at the reference
    /// pose) weighs `(σ(z, 0)/σ(z, θ))²`, so grazing surfaces, whose structured-light depth is several times
    /// noisier, count less, and a frontal one as before. `None` (default): every depth residual weighs the same.
    /// Measured (15 Dec, ninth session; `results/basin_notes.md`, "What the RGB-D twin misses are made of"): twin
    /// RGB-D check 66 / 100 / 25 / 43 / 60 → 59 / 100 / 26 / 48 / 61 % (cracker / sugar / mustard / bleach /
    /// drill); real 0050/000629 at 2 cm / 5° 100 % either way, median ADD cracker 2.1 → 1.5 mm; 600-frame RGB-D
    /// tracks: jitter −7 to +19 %. Mixed, so a switch: `{"depth": {"axial_noise": {}}}`.
    pub axial_noise: Option<AxialNoise>,
    /// The features' own range: with the depth term active (and `depth_jacobian`), the feature residuals are taken
    /// at the point moved by `δ·u` along the viewing direction `u` of the object's centre, where `δ` is a nuisance
    /// parameter that the LM estimates with the pose (a seventh unknown), so that the object's distance is decided
    /// by the depth alone. A template whose picture is slightly too small or too large (a NeRF's scale error)
    /// then costs the features an offset `δ` instead of a rotation. `false`: the features and the depth share the
    /// distance (the paper's eq. 2). It applies at the finest level only (on the coarse levels δ wandered off by
    /// centimetres) and is reported as `LevelReport::feature_range_m`. Default off, measured (15 Dec, thirteenth
    /// session, `results/basin_notes.md`): with `weight` 0.03 and `shading.with_depth` it passes the twin RGB-D check
    /// for the bleach (58 → 98 %) and lifts the mustard (40 → 63 %), but the 600-frame RGB-D tracks lose rotation
    /// for all five objects (bleach 0.084 → 0.132° median); at the default weight it changes little.
    pub free_feature_range: bool,
}

/// Axial depth noise of a structured-light (Kinect-v1 / Xtion class) sensor, metres, after Nguyen, Izadi & Lovell,
/// "Modeling Kinect Sensor Noise for Improved 3D Reconstruction and Tracking" (3DIMPVT 2012):
/// `σ(z, θ) = base + quadratic (z − z0)² + angular / √z · θ² / (π/2 − θ)²`. The defaults are the paper's fit
/// (also the twins' sensor model, `render_scripts/sensor.py`, so on the twins this weighting knows the true noise;
/// the real frames are the independent test). Only the ratio `σ(z, 0)/σ(z, θ)` is used ([`DepthConfig::sigma`]
/// stays the unit of the residual).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AxialNoise {
    /// Constant part, metres.
    pub base: f64,
    /// Coefficient of `(z − z0)²`, metres per square metre.
    pub quadratic: f64,
    /// Depth of the quadratic term's minimum, metres.
    pub z0: f64,
    /// Coefficient of the incidence term `θ²/(π/2 − θ)² / √z`, metres·√metre.
    pub angular: f64,
}

impl Default for AxialNoise {
    fn default() -> Self {
        AxialNoise {
            base: 0.0012,
            quadratic: 0.0019,
            z0: 0.4,
            angular: 0.0001,
        }
    }
}

impl AxialNoise {
    /// `σ(z, θ)`, metres, for depth `z` (metres, > 0) and incidence `theta` (radians, clamped to [0, 89°]).
    pub fn sigma(&self, z: f64, theta: f64) -> f64 {
        let z = z.max(1e-3);
        let theta = theta.clamp(0.0, 89f64.to_radians());
        let q = theta / (std::f64::consts::FRAC_PI_2 - theta);
        self.base + self.quadratic * (z - self.z0).powi(2) + self.angular / z.sqrt() * q * q
    }

    /// The depth residual's weight `(σ(z, 0)/σ(z, θ))²` ∈ (0, 1] at incidence `theta`.
    pub fn weight(&self, z: f64, theta: f64) -> f64 {
        let r = self.sigma(z, 0.0) / self.sigma(z, theta);
        r * r
    }
}

impl DepthConfig {
    /// Whether the depth term takes part (with these settings, given a frame with depth).
    pub fn active(&self) -> bool {
        self.enabled && self.weight > 0.0
    }

    /// Whether the features get their own range ([`DepthConfig::free_feature_range`]): only where the depth term
    /// takes part and observes the distance itself (eq. 5's `∂z/∂ξ`).
    pub fn frees_feature_range(&self) -> bool {
        self.free_feature_range && self.active() && self.depth_jacobian
    }
}

/// The source of the depth gradient `∇D` in the depth Jacobian ([`DepthConfig::gradient`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DepthGradient {
    /// The bilinear gradient of the sensor depth map at the projection `p̂`: the exact derivative of the residual,
    /// but it differentiates the sensor's noise, and that noise is correlated with the residual's own.
    Query,
    /// `∂z/∂(u, v) = −z² (n_x/f_x, n_y/f_y) / (n·p)` of the tangent plane at the point (`n` its normal, from the
    /// reference depth, rotated with the pose): what `∇D_q` is in expectation at the optimum, free of sensor noise
    /// (Fisher scoring; in ICP terms, the model's normals). Points without a normal use `Query`.
    Model,
}

impl Default for DepthConfig {
    fn default() -> Self {
        DepthConfig {
            enabled: true,
            sigma: 0.005,
            weight: 0.3,
            coarse_weight: 0.1,
            robust_scale: 0.5,
            depth_jacobian: true,
            max_discontinuity: 0.02,
            gradient: DepthGradient::Model,
            axial_noise: None,
            free_feature_range: false,
        }
    }
}

/// Masks applied before and during optimisation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MaskConfig {
    /// Reference opacity at a point's pixel must be at least this (0–1) for the point to be visible.
    pub min_opacity: f64,
    /// Visibility z-test: `|D_ref(p_ref) − z_ref| ≤` this, metres.
    pub visibility_tol: f64,
    /// Occlusion mask: points whose sensor depth (RGB-D), or the rendered depth of other tracked objects at their
    /// estimates (`QueryFrame::occluder_depth`, RGB and RGB-D), is nearer than their reference depth by more than
    /// `occlusion_threshold` get weight 0.
    pub occlusion: bool,
    /// Occlusion threshold, metres.
    pub occlusion_threshold: f64,
    /// A point is occluded if any sensor depth within this many full-resolution pixels of its projection is
    /// nearer by the threshold: points next to an occluder's edge have unreliable residuals (measured: without it
    /// LM stalls at the edge).
    pub occlusion_dilation: f64,
    /// Compare sensor and point depths after removing their median offset when it is negative (the estimate lies
    /// behind the measured surface): occluders are the points nearer than the *bulk* of the object by the
    /// threshold, so that a start 2 cm too far does not mask the object's own surface.
    pub occlusion_median: bool,
    /// The occlusion mask is not applied at the coarsest this-many optimised levels (0 = at every level).
    pub occlusion_skip_levels: usize,
    /// Points nearer than this many *level* pixels to the reference silhouette are left out at that level: their
    /// features mix in the render's empty background, which the frame does not share (0 keeps every point).
    pub silhouette_margin: f64,
    /// Upper bound of that margin in *full-resolution* pixels (`None` = no bound). The default 12 px equals
    /// 3 level pixels at stride 4, so it only matters for a coarser level (stride 8 would otherwise leave out
    /// everything within 24 px of the silhouette: most of a narrow object such as the mustard bottle).
    pub silhouette_margin_max_px: Option<f64>,
    /// Query segmentation mask ([`super::query_mask`]): `Some(r)` samples the query only where the reference's
    /// opacity at the previous pose (≥ `min_opacity`), dilated by `r` full-resolution pixels, covers it (features
    /// elsewhere become 0); `None` samples the whole query.
    pub query_mask_radius: Option<f64>,
    /// Occlusion from the features when no depth occlusion mask applies (RGB, or `occlusion` off): see
    /// [`FeatureOutliers`]. `None` = off.
    pub feature_outliers: Option<FeatureOutliers>,
}

/// An occlusion mask from the features alone, for frames without depth: at the start of a level, a point whose
/// feature residual (on the `test_stride` level, at the level's start pose) has a norm above `threshold` is an
/// outlier, and outliers are left out (weight 0 for the level; with `own_outlier = false` every point there) where
/// they make up at least `min_fraction` of the points projecting into the same `cell_px` × `cell_px`
/// full-resolution cell (its 3 × 3 cells pooled). Off by default; the defaults here are the best of three variants
/// measured on the 15 RGB twin tracks (`results/basin_notes.md`, "RGB occlusion without depth"). An occluder covers a contiguous patch of the
/// object, so its points disagree together; a misaligned texture edge gives thin lines of large residuals, which
/// the pooling leaves in.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FeatureOutliers {
    /// Residual norm above which a point is an outlier (normalised-feature units; features have norm ≤ 1, so
    /// residual norms lie in 0–2).
    pub threshold: f64,
    /// Cell side, full-resolution pixels.
    pub cell_px: f64,
    /// Fraction of outliers among the pooled cells' points from which the cell's points are left out.
    pub min_fraction: f64,
    /// Fewest points in the pooled cells for a decision (fewer: the points are kept).
    pub min_points: usize,
    /// The mask is not applied at the coarsest this-many optimised levels (their start is the least reliable).
    pub skip_levels: usize,
    /// The residuals are taken at the pyramid level of this stride (the coarsest level if there is none), whatever
    /// level is being optimised: on fine levels a textureless surface's normalised features are mostly noise, and
    /// its residuals there are as large as an occluder's (measured on twin 0055, `results/basin_notes.md`).
    pub test_stride: u32,
    /// Leave out only points that are outliers themselves (in an outlier neighbourhood); `false` leaves out every
    /// point of such a neighbourhood.
    pub own_outlier: bool,
}

impl Default for FeatureOutliers {
    fn default() -> Self {
        FeatureOutliers {
            threshold: 0.5,
            cell_px: 8.0,
            min_fraction: 0.5,
            min_points: 8,
            skip_levels: 1,
            test_stride: 2,
            own_outlier: true,
        }
    }
}

impl Default for MaskConfig {
    fn default() -> Self {
        MaskConfig {
            min_opacity: 0.5,
            visibility_tol: 0.003,
            occlusion: true,
            occlusion_threshold: 0.02,
            occlusion_dilation: 4.0,
            occlusion_median: true,
            occlusion_skip_levels: 0,
            silhouette_margin: 3.0,
            silhouette_margin_max_px: Some(12.0),
            query_mask_radius: None,
            feature_outliers: None,
        }
    }
}

/// Everything the alignment of one object in one frame needs to know.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AlignConfig {
    /// Barron scale c of the feature residual (normalised-feature units; features have norm ≤ 1).
    pub feature_robust_scale: f64,
    /// Barron shape α of the feature residual's robust cost ([`super::robust::barron`]): 0 (Cauchy, PixLoc's and
    /// the default) or negative (redescending, so that occluders, which RGB has no depth to find, pull less).
    /// Applies at the finest `feature_robust_alpha_levels` levels; the coarser ones keep α = 0 (their residuals
    /// are large while the start is far off, and a redescending cost there would ignore the points that bring it in).
    pub feature_robust_alpha: f64,
    /// See `feature_robust_alpha` (0 = none of the levels).
    pub feature_robust_alpha_levels: usize,
    /// Levenberg–Marquardt settings.
    pub lm: LmConfig,
    /// The depth term.
    pub depth: DepthConfig,
    /// Visibility and occlusion masks.
    pub masks: MaskConfig,
    /// Optimise only the finest `n` pyramid levels (`None` = all levels, coarse to fine).
    pub finest_levels: Option<usize>,
    /// Render–align passes of [`super::refine`]: each pass after the first re-renders the reference at the pose the
    /// previous pass reached (1 = the original single render per frame).
    pub passes: usize,
    /// Composite the reference render over the frame's own pixels before extracting its features
    /// ([`super::ReferenceView::composited_over`]); `false` keeps the renderer's empty background.
    pub composite_background: bool,
    /// `Some(m)`: [`super::refine`] extracts the query's features only over the reference crop grown by `m`
    /// full-resolution pixels on each side (much cheaper than the whole frame); `None`: use the features the
    /// [`super::QueryFrame`] already has. The margin must cover the descriptor's support at the coarsest level
    /// (measured: 32 px lost 1 of 100 RGB-D trials and 2 of 30 occluded ones at stride 4; 48 px lost none).
    pub query_roi_margin: Option<u32>,
    /// Extra pixels on each side of the extracted query region beyond `query_roi_margin`, so that the next pass of
    /// the same frame, whose reference crop moved by a few pixels, can reuse the features ([`super::roi`]).
    pub query_roi_slack: u32,
    /// Give each pyramid level its own query region, the margin scaled by its stride ([`super::roi`]): the fine
    /// levels, which cost the most, then cover much less than the coarse level's context.
    pub query_roi_per_level: bool,
    /// A motion prior on every level but the finest: their cost gains `w_t‖t − t₀‖² + w_r‖log(R R₀ᵀ)‖²`, the
    /// deviation of the object's pose from the pass's start `T₀` (camera frame), with `w_t` this field's
    /// `translation` (cost per point per m²) and `w_r` its `rotation` (per rad²). The coarse levels, whose cost
    /// along the viewing ray can be nearly flat in RGB, then cannot slide the estimate far away; the finest level
    /// is left free, so the prior does not bias the result it converges to. Only without a depth term (RGB, or
    /// depth switched off): depth observes the distance along the ray at every level, and with depth the prior
    /// cost the synthetic single-pass check 95 → 90 % at the RGB-D cache thresholds. `None` = no prior. Default
    /// [`MotionPrior::default`] (14 Dec, seventh session; `results/basin_notes.md`, "A motion prior on the coarse
    /// levels"): over the 600-frame twin tracks in RGB the relocalisations fall 613 → 60 (cracker 4 → 0, mustard
    /// 9 → 0, bleach 599 → 60) and ADD < 15 % averages 0.932 → 0.993, while the twin check is unchanged.
    pub coarse_motion_prior: Option<MotionPrior>,
    /// Shading transfer ([`super::shading`]): each pass fits the frame's shading of the object as a function of the
    /// surface normal (first-order spherical harmonics in linear intensity, robust least squares at the pass's
    /// start pose) and multiplies the reference colour by it before the reference features are extracted, so that
    /// an albedo template meets a frame under directional light. `None`: the reference as rendered. Default
    /// [`super::shading::ShadingConfig::default`], which transfers in RGB only (`with_depth = false`). Measured
    /// (15 Dec, twelfth session; `results/basin_notes.md`, "Shading transfer"): twin RGB check bleach 83 → 100 %,
    /// mustard 0 → 9 % (median rotation error 0.27 → 0.09°), the boxes and the drill unchanged at 100 %; 600-frame
    /// RGB twin tracks: bleach relocalisations 50 → 6 and median ADD 2.2 → 1.8 mm, mustard 2.5 → 1.4 mm, the
    /// others within 0.06 mm; RGB tracking fps 0.97–1.12× without it (`bench-track`, interleaved).
    pub shading: Option<super::shading::ShadingConfig>,
}

/// Weights of [`AlignConfig::coarse_motion_prior`]. The defaults were set from the cost's slope, not tuned: along
/// the viewing ray the stride-4 RGB cost of the mustard (twin 0052/52, reference at the GT) falls by about 0.003 per
/// 10 cm (0.03 per m), so `w_t = 2` per m² outweighs it beyond ~1 cm of travel, while the lateral and fine-level
/// curvatures (tens per m²) are barely touched; `w_r = 0.1` per rad² gives 3° about the weight of 1 cm.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MotionPrior {
    /// `w_t`, cost per point per square metre of translation from the start.
    pub translation: f64,
    /// `w_r`, cost per point per square radian of rotation from the start.
    pub rotation: f64,
}

impl Default for MotionPrior {
    fn default() -> Self {
        MotionPrior {
            translation: 2.0,
            rotation: 0.1,
        }
    }
}

impl Default for AlignConfig {
    fn default() -> Self {
        AlignConfig {
            feature_robust_scale: 0.1,
            feature_robust_alpha: 0.0,
            feature_robust_alpha_levels: 2,
            lm: LmConfig::default(),
            depth: DepthConfig::default(),
            masks: MaskConfig::default(),
            finest_levels: None,
            passes: 2,
            composite_background: true,
            query_roi_margin: Some(48),
            query_roi_slack: 8,
            query_roi_per_level: true,
            coarse_motion_prior: Some(MotionPrior::default()),
            shading: Some(super::shading::ShadingConfig::default()),
        }
    }
}

/// A configuration that cannot track, refused before any frame: the field (a dotted path, e.g.
/// `lm.max_iterations`) and what is wrong with it.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("field `{field}`: {msg}")]
pub struct ConfigError {
    /// The field, as a dotted path from the configuration's root.
    pub field: String,
    /// What is wrong.
    pub msg: String,
}

impl ConfigError {
    /// An error on `field`.
    pub fn new(field: impl Into<String>, msg: impl Into<String>) -> Self {
        ConfigError {
            field: field.into(),
            msg: msg.into(),
        }
    }
    /// The same error with `prefix.` in front of its field.
    pub fn under(mut self, prefix: &str) -> Self {
        self.field = format!("{prefix}.{}", self.field);
        self
    }
}

/// `v` must be finite and > 0.
fn positive(field: &str, v: f64) -> Result<(), ConfigError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(ConfigError::new(field, format!("{v}: must be a finite number > 0")))
    }
}

/// `v` must be finite and ≥ 0.
fn non_negative(field: &str, v: f64) -> Result<(), ConfigError> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(ConfigError::new(field, format!("{v}: must be a finite number ≥ 0")))
    }
}

impl LmConfig {
    /// Refuses settings under which the LM cannot take a step: no iteration cap (or only zeros), damping that is
    /// not positive or not ordered `lambda_min ≤ lambda_init ≤ lambda_max`, a factor ≤ 1, negative tolerances.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if self.max_iterations.is_empty() {
            return Err(ConfigError::new(
                "max_iterations",
                "empty: no level would iterate (one cap per level, coarse to fine, e.g. [30, 30, 30])",
            ));
        }
        if self.max_iterations.iter().all(|n| *n == 0) {
            return Err(ConfigError::new(
                "max_iterations",
                format!("{:?}: every cap is 0, no level would iterate", self.max_iterations),
            ));
        }
        positive("lambda_init", self.lambda_init)?;
        positive("lambda_max", self.lambda_max)?;
        non_negative("lambda_min", self.lambda_min)?;
        if !(self.lambda_min <= self.lambda_init && self.lambda_init <= self.lambda_max) {
            return Err(ConfigError::new(
                "lambda_init",
                format!(
                    "{} is not between lambda_min {} and lambda_max {}",
                    self.lambda_init, self.lambda_min, self.lambda_max
                ),
            ));
        }
        if !(self.lambda_factor.is_finite() && self.lambda_factor > 1.0) {
            return Err(ConfigError::new(
                "lambda_factor",
                format!("{}: must be a finite number > 1", self.lambda_factor),
            ));
        }
        non_negative("step_tol_translation", self.step_tol_translation)?;
        non_negative("step_tol_rotation", self.step_tol_rotation)?;
        non_negative("gradient_tol", self.gradient_tol)?;
        if !(self.coarse_step_tol_scale.is_finite() && self.coarse_step_tol_scale >= 1.0) {
            return Err(ConfigError::new(
                "coarse_step_tol_scale",
                format!("{}: must be a finite number ≥ 1", self.coarse_step_tol_scale),
            ));
        }
        Ok(())
    }
}

impl DepthConfig {
    /// Refuses a depth term that cannot be evaluated: σ_d, the robust scale and the discontinuity bound must be
    /// positive, the weights ≥ 0.
    pub fn validate(&self) -> Result<(), ConfigError> {
        positive("sigma", self.sigma)?;
        non_negative("weight", self.weight)?;
        non_negative("coarse_weight", self.coarse_weight)?;
        positive("robust_scale", self.robust_scale)?;
        positive("max_discontinuity", self.max_discontinuity)?;
        if let Some(a) = &self.axial_noise {
            positive("axial_noise.base", a.base)?;
            non_negative("axial_noise.quadratic", a.quadratic)?;
            non_negative("axial_noise.angular", a.angular)?;
        }
        Ok(())
    }
}

impl MaskConfig {
    /// Refuses masks that keep no point or compare against nonsense: opacity within 0–1, tolerances and
    /// thresholds ≥ 0.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if !(0.0..=1.0).contains(&self.min_opacity) {
            return Err(ConfigError::new(
                "min_opacity",
                format!("{}: must lie in 0–1", self.min_opacity),
            ));
        }
        positive("visibility_tol", self.visibility_tol)?;
        non_negative("occlusion_threshold", self.occlusion_threshold)?;
        non_negative("occlusion_dilation", self.occlusion_dilation)?;
        non_negative("silhouette_margin", self.silhouette_margin)?;
        if let Some(m) = self.silhouette_margin_max_px {
            non_negative("silhouette_margin_max_px", m)?;
        }
        if let Some(r) = self.query_mask_radius {
            non_negative("query_mask_radius", r)?;
        }
        if let Some(f) = &self.feature_outliers {
            positive("feature_outliers.threshold", f.threshold)?;
            positive("feature_outliers.cell_px", f.cell_px)?;
            non_negative("feature_outliers.min_fraction", f.min_fraction)?;
        }
        Ok(())
    }
}

impl AlignConfig {
    /// Refuses a configuration under which no frame could be refined, or whose numbers are not numbers, naming
    /// the field: empty or all-zero iteration caps, non-positive damping, no pass, `finest_levels: 0`, a robust
    /// scale ≤ 0, and the checks of [`LmConfig::validate`], [`DepthConfig::validate`], [`MaskConfig::validate`].
    pub fn validate(&self) -> Result<(), ConfigError> {
        self.lm.validate().map_err(|e| e.under("lm"))?;
        self.depth.validate().map_err(|e| e.under("depth"))?;
        self.masks.validate().map_err(|e| e.under("masks"))?;
        positive("feature_robust_scale", self.feature_robust_scale)?;
        if !(self.feature_robust_alpha.is_finite() && self.feature_robust_alpha <= 0.0) {
            return Err(ConfigError::new(
                "feature_robust_alpha",
                format!("{}: must be 0 (Cauchy) or negative", self.feature_robust_alpha),
            ));
        }
        if self.passes == 0 {
            return Err(ConfigError::new(
                "passes",
                "0: no render–align pass would run (1 or more)",
            ));
        }
        if self.finest_levels == Some(0) {
            return Err(ConfigError::new(
                "finest_levels",
                "0: no pyramid level would be optimised (null = all levels)",
            ));
        }
        if let Some(p) = &self.coarse_motion_prior {
            non_negative("coarse_motion_prior.translation", p.translation)?;
            non_negative("coarse_motion_prior.rotation", p.rotation)?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod validate_tests {
    use super::*;

    #[test]
    fn the_default_is_valid_and_each_untrackable_setting_is_named() {
        AlignConfig::default().validate().unwrap();
        let field = |f: &dyn Fn(&mut AlignConfig)| {
            let mut c = AlignConfig::default();
            f(&mut c);
            c.validate().unwrap_err().field
        };
        assert_eq!(field(&|c| c.lm.max_iterations.clear()), "lm.max_iterations");
        assert_eq!(field(&|c| c.lm.max_iterations = vec![0, 0]), "lm.max_iterations");
        assert_eq!(field(&|c| c.lm.lambda_init = 0.0), "lm.lambda_init");
        assert_eq!(field(&|c| c.lm.lambda_init = -1.0), "lm.lambda_init");
        assert_eq!(field(&|c| c.lm.lambda_factor = 1.0), "lm.lambda_factor");
        assert_eq!(field(&|c| c.lm.lambda_max = f64::NAN), "lm.lambda_max");
        assert_eq!(field(&|c| c.passes = 0), "passes");
        assert_eq!(field(&|c| c.finest_levels = Some(0)), "finest_levels");
        assert_eq!(field(&|c| c.depth.sigma = 0.0), "depth.sigma");
        assert_eq!(field(&|c| c.masks.min_opacity = 2.0), "masks.min_opacity");
        assert_eq!(field(&|c| c.feature_robust_scale = -0.1), "feature_robust_scale");
        // a cap of 0 on some levels is a choice (those levels are skipped), not an error
        let mut c = AlignConfig::default();
        c.lm.max_iterations = vec![0, 0, 30];
        c.validate().unwrap();
    }
}
