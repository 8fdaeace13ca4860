//! The reference cache: a rendered reference is reused while the requested pose stays near the pose it was
//! rendered at.
//!
//! # Contract
//! - A request `(K, T)` hits an entry rendered with the same `K` at `T_r` when `‖t − t_r‖ ≤ max_translation`
//!   (metres) and the geodesic angle of `R·R_rᵀ` is `≤ max_rotation` (radians); among hits the nearest in translation
//!   is used. A hit returns the stored view *unchanged* (rendered at `T_r`): the optimizer then starts from `T` with
//!   a reference at `T_r`, which [`super::PreparedReference`] handles (visibility and features use the view's pose).
//! - Bounded: at most `capacity` views, least recently used evicted first. Thresholds 0 never hit (the original's
//!   bug was exactly that: threshold 0 and unbounded growth).
//! - Thresholds depend on the mode ([`CacheConfig::for_depth`]): RGB 2 mm / 0.5°, RGB-D 6 mm / 1.5°; 8 views.
//!   Synthetic measurement, `convergence_tests::single_pass_precision_vs_reference_offset`: one render–align pass
//!   (what a hit amounts to) from a reference rendered off the truth by 1 mm/0.25°, 2 mm/0.5°, 5 mm/1°, 6 mm/1.5°,
//!   10 mm/3° reached RGB 2 mm/0.2° in 100/100/90/90/85 % and RGB-D 1 mm/0.1° in 100/100/100/95/100 % of 20 trials
//!   (box scene, 2026-12-14); the test asserts ≥ 95 % at both defaults. Twin measurement (2026-12-14, `pixtrack
//!   bench-track --cache on --cache-config '{"max_translation": …, "max_rotation": …}'`, oracle protocol), hit
//!   rate and accuracy against the threshold, five clips (cracker 0050, sugar 0049, mustard 0050, bleach 0051,
//!   drill 0050) frames 1–100, and mustard 0050, drill 0050, sugar 0051 frames 1–600:
//!
//!   | threshold | RGB hit rate | RGB-D hit rate | accuracy against 2 mm / 0.5° |
//!   |---|---|---|---|
//!   | 2 mm / 0.5° | 0.55–0.70 | 0.48–0.70 | — |
//!   | 4 mm / 1.0° | 0.78–0.85 | 0.79–0.85 | no loss (RGB: mustard 600 frames 2 relocalisations instead of 3; cracker and bleach 0050/0051 600 frames also checked) |
//!   | 6 mm / 1.5° | 0.86–0.91 | 0.87–0.91 | RGB-D no loss; RGB mustard 600 frames 17 relocalisations instead of 3, ADD < 15 % 0.97 instead of 0.99 |
//!   | 10 mm / 2.0° | 0.91–0.95 | 0.91–0.95 | RGB-D no loss (median ADD within 0.01 mm, jitter within 0.02 mm / 0.05°); RGB mustard 8 relocalisations |
//!
//!   Every row: `results/cache_thresholds.md`. RGB-D takes 6 mm / 1.5° (no loss on the twins up to 10 mm / 2°, and
//!   ≥ 95 % in the synthetic test); RGB keeps 2 mm / 0.5°: 4 mm / 1° lost nothing on the twins but fails the
//!   synthetic single-pass criterion (90 %).
//! - [`CachedRenderer`] wraps any [`ReferenceRenderer`] and is itself one, so the cache plugs in without changing
//!   the tracker loop; hits, misses and the hit rate are in [`CacheStats`].

use std::collections::VecDeque;
use std::sync::{Arc, Mutex};

use geometry::{Intrinsics, Pose};
use serde::{Deserialize, Serialize};

use super::reference::{ReferenceRenderer, ReferenceView, RenderError};
use crate::lie::pose_distance;

/// Cache settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct CacheConfig {
    /// Reuse a view while the pose is within this translation of its render pose, metres.
    pub max_translation: f64,
    /// … and within this geodesic rotation, radians.
    pub max_rotation: f64,
    /// `max_translation` for frames with sensor depth (RGB-D), metres: the depth term pins the pose from a
    /// reference farther away (see the measurement in the module doc).
    pub depth_max_translation: f64,
    /// `max_rotation` for frames with sensor depth (RGB-D), radians.
    pub depth_max_rotation: f64,
    /// Most views kept (LRU).
    pub capacity: usize,
}

impl Default for CacheConfig {
    fn default() -> Self {
        CacheConfig {
            max_translation: 0.002,
            max_rotation: 0.5f64.to_radians(),
            depth_max_translation: 0.006,
            depth_max_rotation: 1.5f64.to_radians(),
            capacity: 8,
        }
    }
}

impl CacheConfig {
    /// The configuration a tracker uses: with `depth` (RGB-D frames) the `depth_*` thresholds replace `max_*`.
    pub fn for_depth(&self, depth: bool) -> CacheConfig {
        let mut c = self.clone();
        if depth {
            c.max_translation = self.depth_max_translation;
            c.max_rotation = self.depth_max_rotation;
        }
        c
    }
}

/// Hit/miss counters.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct CacheStats {
    /// Requests served from the cache.
    pub hits: u64,
    /// Requests that rendered.
    pub misses: u64,
    /// Views evicted.
    pub evictions: u64,
}

impl CacheStats {
    /// `hits / (hits + misses)`, 0 before any request.
    pub fn hit_rate(&self) -> f64 {
        let n = self.hits + self.misses;
        if n == 0 {
            0.0
        } else {
            self.hits as f64 / n as f64
        }
    }
}

/// An LRU cache of reference views (front = most recently used).
#[derive(Debug, Default)]
pub struct ReferenceCache {
    cfg: CacheConfig,
    entries: VecDeque<Arc<ReferenceView>>,
    stats: CacheStats,
}

impl ReferenceCache {
    /// An empty cache.
    pub fn new(cfg: CacheConfig) -> Self {
        ReferenceCache {
            cfg,
            entries: VecDeque::new(),
            stats: CacheStats::default(),
        }
    }

    /// The counters so far.
    pub fn stats(&self) -> CacheStats {
        self.stats
    }

    /// Views held.
    pub fn len(&self) -> usize {
        self.entries.len()
    }

    /// Whether no view is held.
    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    /// A stored view usable for `(k, pose)`, moved to the front; counts a hit or a miss.
    pub fn lookup(&mut self, k: &Intrinsics, pose: &Pose) -> Option<Arc<ReferenceView>> {
        let best = self
            .entries
            .iter()
            .enumerate()
            .filter(|(_, v)| v.k == *k)
            .map(|(i, v)| (i, pose_distance(&v.t_cam_obj, pose)))
            .filter(|(_, (dt, dr))| *dt <= self.cfg.max_translation && *dr <= self.cfg.max_rotation)
            .min_by(|a, b| a.1 .0.total_cmp(&b.1 .0))
            .map(|(i, _)| i);
        match best {
            Some(i) => {
                self.stats.hits += 1;
                let v = self.entries.remove(i).expect("index from enumerate");
                self.entries.push_front(v.clone());
                Some(v)
            }
            None => {
                self.stats.misses += 1;
                None
            }
        }
    }

    /// Stores a freshly rendered view, evicting the least recently used beyond capacity.
    pub fn insert(&mut self, view: Arc<ReferenceView>) {
        if self.cfg.capacity == 0 {
            return;
        }
        self.entries.push_front(view);
        while self.entries.len() > self.cfg.capacity {
            self.entries.pop_back();
            self.stats.evictions += 1;
        }
    }
}

/// A renderer with a reference cache in front of it.
#[derive(Debug)]
pub struct CachedRenderer<R> {
    inner: R,
    cache: Mutex<ReferenceCache>,
}

impl<R: ReferenceRenderer> CachedRenderer<R> {
    /// Wraps `inner` with a cache configured by `cfg`.
    pub fn new(inner: R, cfg: CacheConfig) -> Self {
        CachedRenderer {
            inner,
            cache: Mutex::new(ReferenceCache::new(cfg)),
        }
    }

    /// The cache's counters.
    pub fn stats(&self) -> CacheStats {
        self.cache.lock().map(|c| c.stats()).unwrap_or_default()
    }
}

impl<R: ReferenceRenderer> ReferenceRenderer for CachedRenderer<R> {
    fn render(&self, k: &Intrinsics, t_cam_obj: &Pose) -> Result<ReferenceView, RenderError> {
        let poisoned = || RenderError("reference cache lock poisoned".into());
        if let Some(v) = self.cache.lock().map_err(|_| poisoned())?.lookup(k, t_cam_obj) {
            return Ok((*v).clone());
        }
        let view = self.inner.render(k, t_cam_obj)?;
        self.cache
            .lock()
            .map_err(|_| poisoned())?
            .insert(Arc::new(view.clone()));
        Ok(view)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::align::synthetic::SyntheticScene;
    use crate::lie::exp_so3;
    use nalgebra::{Translation3, Vector3};

    fn k() -> Intrinsics {
        Intrinsics {
            fx: 200.0,
            fy: 210.0,
            cx: 40.3,
            cy: 30.7,
            width: 80,
            height: 60,
        }
    }

    fn pose(dx: f64, rot_deg: f64) -> Pose {
        Pose::from_parts(
            Translation3::new(dx, 0.0, 0.5),
            exp_so3(&(Vector3::new(0.0, 1.0, 0.0) * rot_deg.to_radians())),
        )
    }

    #[test]
    fn hits_within_thresholds_and_misses_outside() {
        let scene = SyntheticScene::new(Vector3::new(0.03, 0.02, 0.02), 1);
        let r = CachedRenderer::new(
            scene,
            CacheConfig {
                max_translation: 0.002,
                max_rotation: 1f64.to_radians(),
                capacity: 2,
                ..Default::default()
            },
        );
        let a = r.render(&k(), &pose(0.0, 0.0)).unwrap();
        let b = r.render(&k(), &pose(0.0015, 0.5)).unwrap();
        assert_eq!(b.t_cam_obj, a.t_cam_obj, "a hit returns the stored render");
        let c = r.render(&k(), &pose(0.003, 0.0)).unwrap();
        assert_ne!(c.t_cam_obj, a.t_cam_obj);
        r.render(&k(), &pose(0.0, 1.5)).unwrap();
        let s = r.stats();
        assert_eq!((s.hits, s.misses), (1, 3));
        assert!((s.hit_rate() - 0.25).abs() < 1e-12);
        // Capacity 2: three renders evicted the least recently used one.
        assert_eq!(s.evictions, 1);
    }

    #[test]
    fn depth_thresholds_replace_the_colour_ones_for_rgbd() {
        let c = CacheConfig::default();
        let (rgb, rgbd) = (c.for_depth(false), c.for_depth(true));
        assert_eq!(
            (rgb.max_translation, rgb.max_rotation),
            (c.max_translation, c.max_rotation)
        );
        assert_eq!(
            (rgbd.max_translation, rgbd.max_rotation),
            (c.depth_max_translation, c.depth_max_rotation)
        );
        // A request 4 mm from the stored view: a miss in RGB, a hit in RGB-D.
        let scene = SyntheticScene::new(Vector3::new(0.03, 0.02, 0.02), 1);
        for (cfg, hit) in [(rgb, false), (rgbd, true)] {
            let mut cache = ReferenceCache::new(cfg);
            cache.insert(Arc::new(scene.reference(&k(), &pose(0.0, 0.0), 2)));
            assert_eq!(cache.lookup(&k(), &pose(0.004, 0.0)).is_some(), hit);
        }
    }

    #[test]
    fn zero_thresholds_never_hit_and_capacity_bounds_growth() {
        let scene = SyntheticScene::new(Vector3::new(0.03, 0.02, 0.02), 1);
        let mut cache = ReferenceCache::new(CacheConfig {
            max_translation: 0.0,
            max_rotation: 0.0,
            capacity: 3,
            ..Default::default()
        });
        for i in 0..10 {
            let p = pose(i as f64 * 1e-4, 0.0);
            if cache.lookup(&k(), &p).is_none() {
                cache.insert(Arc::new(scene.reference(&k(), &p, 2)));
            }
        }
        assert_eq!(cache.stats().hits, 0);
        assert_eq!(cache.len(), 3);
    }
}
