//! The object asset: one directory per object with the NeRF (hash grid and baked grid), the 3D points, the
//! diameter and AABB, and a JSON manifest.
//!
//! ```text
//! <dir>/manifest.json   format_version, object, mesh_sha256, aabb, diameter, configs, training report, metrics
//! <dir>/hashgrid.bin    hash-grid parameters, MLP, occupancy grid        (blob kind "hashgrid")
//! <dir>/baked.bin       sparse brick grid: index, brick vertices         (blob kind "baked")
//! <dir>/points.json     surface points, normals, texture scores (object frame, metres)
//! ```
//! Format 2 (written now) stores each brick vertex as 4 bytes (8-bit coded raw density with its range in the
//! header, colour; see [`super::bake`]) and checksums blobs with four FNV-1a lanes; format 1 (still read) stored
//! raw density as f32 and colour as a separate array, with a byte-wise checksum, and is converted on load.
//! Loading is one read per file and no per-element parsing of the large arrays. It refuses a `format_version`
//! newer than [`FORMAT_VERSION`] ([`NerfError::NewerVersion`]) and reports a corrupt or inconsistent file as
//! [`NerfError::Corrupt`] naming the file and the field.

use super::bake::{BakeConfig, BakedGrid, S_LO};
use super::blob;
use super::field::S_MAX;
use super::field::{Field, UnitCube};
use super::hash::{HashConfig, HashEncoding};
use super::mlp::Mlp;
use super::occupancy::OccupancyGrid;
use super::points::{ObjectPoints, PointsConfig};
use super::render::MarchParams;
use super::train::{NerfModel, TrainConfig, TrainReport};
use super::NerfError;
use serde::{Deserialize, Serialize};
use serde_json::json;
use std::path::Path;

/// The newest asset format this build writes and reads.
pub const FORMAT_VERSION: u32 = 2;

/// The asset's JSON manifest.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    /// Asset format version.
    pub format_version: u32,
    /// Object name (YCB, e.g. `006_mustard_bottle`).
    pub object: String,
    /// SHA-256 of the source mesh (from the views' `transforms.json`).
    pub mesh_sha256: String,
    /// Object AABB minimum, metres, YCB-Video model frame.
    pub aabb_min: [f64; 3],
    /// Object AABB maximum, metres.
    pub aabb_max: [f64; 3],
    /// Largest distance between two of the object's surface points, metres.
    pub diameter_m: f64,
    /// The cube the field lives in.
    pub cube: UnitCube,
    /// Training configuration.
    pub train_config: TrainConfig,
    /// Baking configuration.
    pub bake_config: BakeConfig,
    /// Point selection configuration.
    pub points_config: PointsConfig,
    /// Training summary.
    pub train_report: TrainReport,
    /// Evaluation metrics (filled by `pixtrack nerf eval`), free-form JSON.
    #[serde(default)]
    pub eval: serde_json::Value,
    /// Size factor the tracker applies to the NeRF's object (about the object origin; its points and renders),
    /// set by `pixtrack nerf calibrate` so that refinement from the GT of the asset's held-out views has no bias
    /// along the viewing ray in RGB. 1 (the default, and what older manifests read as) = as trained. The grid,
    /// the points file and `pixtrack nerf eval` stay at the trained scale.
    #[serde(default = "unit_scale")]
    pub scale: f64,
}

fn unit_scale() -> f64 {
    1.0
}

impl Manifest {
    /// Writes `dir/manifest.json` through a temporary file and a rename, so that a crash leaves the old manifest
    /// or the new one, never half of one.
    pub fn save(&self, dir: &Path) -> Result<(), NerfError> {
        let path = dir.join("manifest.json");
        let tmp = dir.join("manifest.json.tmp");
        let text =
            serde_json::to_string_pretty(self).map_err(|e| NerfError::corrupt(&path, "manifest", e.to_string()))?;
        std::fs::write(&tmp, text + "\n").map_err(|e| NerfError::io(&tmp, e))?;
        std::fs::rename(&tmp, &path).map_err(|e| NerfError::io(&path, e))
    }
}

/// Everything the tracker needs about one object.
#[derive(Debug, Clone)]
pub struct ObjectAsset {
    /// The manifest.
    pub manifest: Manifest,
    /// The trained hash-grid NeRF (for evaluation and re-baking).
    pub model: NerfModel,
    /// The baked grid (for reference renders).
    pub baked: BakedGrid,
    /// Surface points for alignment.
    pub points: ObjectPoints,
}

fn u8s(v: &[bool]) -> Vec<u8> {
    v.iter().map(|b| *b as u8).collect()
}

fn field_of<T: serde::de::DeserializeOwned>(path: &Path, h: &serde_json::Value, key: &str) -> Result<T, NerfError> {
    let v = h.get(key).ok_or_else(|| NerfError::corrupt(path, key, "missing"))?;
    serde_json::from_value(v.clone()).map_err(|e| NerfError::corrupt(path, key, e.to_string()))
}

/// A text file of the asset (a regular file: see [`blob::read_regular`]).
fn read_text(path: &Path) -> Result<String, NerfError> {
    String::from_utf8(blob::read_regular(path)?).map_err(|_| NerfError::corrupt(path, "file", "not UTF-8 text"))
}

fn check_version(path: &Path, found: u32) -> Result<(), NerfError> {
    if found > FORMAT_VERSION {
        return Err(NerfError::NewerVersion {
            path: path.to_path_buf(),
            found,
            supported: FORMAT_VERSION,
        });
    }
    Ok(())
}

/// Reads `baked.bin` of format 1 (f32 density and 3-byte colour arrays) or 2 (4-byte vertices).
fn load_baked(bpath: &Path) -> Result<BakedGrid, NerfError> {
    let blob = blob::read(bpath, "baked")?;
    let h = &blob.header;
    let version: u32 = field_of(bpath, h, "format_version")?;
    check_version(bpath, version)?;
    let n_arrays = if version >= 2 { 2 } else { 3 };
    if blob.len() != n_arrays {
        return Err(NerfError::corrupt(
            bpath,
            "arrays",
            format!("expected {n_arrays}, found {}", blob.len()),
        ));
    }
    let res: usize = field_of(bpath, h, "res")?;
    let brick: usize = field_of(bpath, h, "brick")?;
    if res == 0 || res > 1024 || brick == 0 || brick > 64 {
        return Err(NerfError::corrupt(
            bpath,
            "res/brick",
            format!("implausible {res}/{brick}"),
        ));
    }
    let head = BakedGrid {
        cube: field_of(bpath, h, "cube")?,
        res,
        brick,
        march: field_of(bpath, h, "march")?,
        index: blob::bytes_i32(blob.array(0)).ok_or_else(|| NerfError::corrupt(bpath, "index", "bad length"))?,
        vertices: Vec::new(),
        accel: Default::default(),
    };
    let mut baked = if version >= 2 {
        let (lo, hi): (f32, f32) = (field_of(bpath, h, "s_lo")?, field_of(bpath, h, "s_max")?);
        if lo != S_LO || hi != S_MAX {
            return Err(NerfError::corrupt(
                bpath,
                "s_lo/s_max",
                format!("density code range [{lo}, {hi}] differs from this build's [{S_LO}, {S_MAX}]"),
            ));
        }
        let bytes = blob.array(1);
        if bytes.len() % 4 != 0 {
            return Err(NerfError::corrupt(bpath, "vertices", "length not a multiple of 4"));
        }
        let vertices = bytes.chunks_exact(4).map(|c| [c[0], c[1], c[2], c[3]]).collect();
        BakedGrid { vertices, ..head }
    } else {
        let raw_density =
            blob::bytes_f32(blob.array(1)).ok_or_else(|| NerfError::corrupt(bpath, "raw_density", "bad length"))?;
        BakedGrid::from_float_vertices(head, &raw_density, blob.array(2))
            .ok_or_else(|| NerfError::corrupt(bpath, "rgb", "length is not 3 × that of raw_density"))?
    };
    if !baked.is_consistent() {
        return Err(NerfError::corrupt(
            bpath,
            "bricks",
            "array sizes or brick indices are inconsistent",
        ));
    }
    baked.refresh_accel();
    Ok(baked)
}

impl ObjectAsset {
    /// Writes the asset into `dir` (created if missing), replacing its files.
    pub fn save(&self, dir: &Path) -> Result<(), NerfError> {
        std::fs::create_dir_all(dir).map_err(|e| NerfError::io(dir, e))?;
        let m = &self.model;
        let hash_path = dir.join("hashgrid.bin");
        blob::write(
            &hash_path,
            "hashgrid",
            &json!({
                "format_version": FORMAT_VERSION,
                "hash": m.field.enc.config(),
                "mlp_sizes": m.field.mlp.sizes(),
                "cube": m.cube,
                "march": m.march,
                "occ_res": m.occ.res,
            }),
            &[
                &blob::f32_bytes(&m.field.enc.params),
                &blob::f32_bytes(&m.field.mlp.params),
                &u8s(&m.occ.hull),
                &blob::f32_bytes(&m.occ.density),
                &u8s(&m.occ.occ),
            ],
        )?;
        let b = &self.baked;
        blob::write(
            &dir.join("baked.bin"),
            "baked",
            &json!({
                "format_version": FORMAT_VERSION,
                "cube": b.cube,
                "res": b.res,
                "brick": b.brick,
                "march": b.march,
                "vertex": "q, r, g, b (u8); raw density s = s_lo + q (s_max - s_lo) / 255",
                "s_lo": S_LO,
                "s_max": S_MAX,
            }),
            &[&blob::i32_bytes(&b.index), b.vertices.as_flattened()],
        )?;
        self.save_points(dir)
    }

    /// Rewrites only `points.json` and `manifest.json` (after re-selecting the points; the NeRF and the baked grid
    /// on disk are left as they are, which also keeps files shared between asset folders untouched).
    pub fn save_points(&self, dir: &Path) -> Result<(), NerfError> {
        let pts_path = dir.join("points.json");
        let pts = serde_json::to_string(&json!({"format_version": FORMAT_VERSION, "points": self.points}))
            .map_err(|e| NerfError::corrupt(&pts_path, "points", e.to_string()))?;
        std::fs::write(&pts_path, pts).map_err(|e| NerfError::io(&pts_path, e))?;
        self.save_manifest(dir)
    }

    /// Rewrites only `manifest.json` (e.g. after evaluation).
    pub fn save_manifest(&self, dir: &Path) -> Result<(), NerfError> {
        self.manifest.save(dir)
    }

    /// Reads the asset from `dir`.
    pub fn load(dir: &Path) -> Result<Self, NerfError> {
        let mpath = dir.join("manifest.json");
        let text = read_text(&mpath)?;
        let raw: serde_json::Value = serde_json::from_str(&text)
            .map_err(|e| NerfError::corrupt(&mpath, format!("line {}", e.line()), e.to_string()))?;
        check_version(&mpath, field_of(&mpath, &raw, "format_version")?)?;
        let manifest: Manifest =
            serde_json::from_value(raw).map_err(|e| NerfError::corrupt(&mpath, "manifest", e.to_string()))?;
        if !(manifest.scale.is_finite() && (0.5..=2.0).contains(&manifest.scale)) {
            return Err(NerfError::corrupt(
                &mpath,
                "scale",
                format!(
                    "{} is not a size factor between 0.5 and 2 (1 = as trained)",
                    manifest.scale
                ),
            ));
        }

        let hpath = dir.join("hashgrid.bin");
        let hb = blob::read(&hpath, "hashgrid")?;
        let h = &hb.header;
        check_version(&hpath, field_of(&hpath, h, "format_version")?)?;
        if hb.len() != 5 {
            return Err(NerfError::corrupt(
                &hpath,
                "arrays",
                format!("expected 5, found {}", hb.len()),
            ));
        }
        let arr: Vec<&[u8]> = (0..5).map(|i| hb.array(i)).collect();
        let hash: HashConfig = field_of(&hpath, h, "hash")?;
        let sizes: Vec<usize> = field_of(&hpath, h, "mlp_sizes")?;
        let occ_res: usize = field_of(&hpath, h, "occ_res")?;
        let f32s = |i: usize, name: &str| {
            blob::bytes_f32(arr[i]).ok_or_else(|| NerfError::corrupt(&hpath, name, "length not a multiple of 4"))
        };
        if hash.levels == 0 || hash.levels > 64 || hash.log2_table > 30 || hash.features == 0 || hash.features > 16 {
            return Err(NerfError::corrupt(
                &hpath,
                "hash",
                format!("implausible configuration {hash:?}"),
            ));
        }
        let enc = HashEncoding::with_params(hash, f32s(0, "hash params")?)
            .ok_or_else(|| NerfError::corrupt(&hpath, "hash params", "count does not match the configuration"))?;
        let mlp = Mlp::with_params(&sizes, f32s(1, "mlp params")?)
            .ok_or_else(|| NerfError::corrupt(&hpath, "mlp params", "count does not match mlp_sizes"))?;
        if sizes.first() != Some(&enc.out_dim()) || sizes.last() != Some(&4) {
            return Err(NerfError::corrupt(&hpath, "mlp_sizes", "do not fit the encoding"));
        }
        let n_occ = occ_res.pow(3);
        let density = f32s(3, "occupancy density")?;
        if arr[2].len() != n_occ || density.len() != n_occ || arr[4].len() != n_occ {
            return Err(NerfError::corrupt(
                &hpath,
                "occupancy",
                format!("expected {n_occ} cells"),
            ));
        }
        let model = NerfModel {
            cube: field_of(&hpath, h, "cube")?,
            field: Field { enc, mlp },
            occ: OccupancyGrid {
                res: occ_res,
                hull: arr[2].iter().map(|b| *b != 0).collect(),
                density,
                occ: arr[4].iter().map(|b| *b != 0).collect(),
            },
            march: field_of::<MarchParams>(&hpath, h, "march")?,
        };

        let baked = load_baked(&dir.join("baked.bin"))?;

        let ppath = dir.join("points.json");
        let text = read_text(&ppath)?;
        let raw: serde_json::Value = serde_json::from_str(&text)
            .map_err(|e| NerfError::corrupt(&ppath, format!("line {}", e.line()), e.to_string()))?;
        check_version(&ppath, field_of(&ppath, &raw, "format_version")?)?;
        let points: ObjectPoints = field_of(&ppath, &raw, "points")?;
        if points.normals.len() != points.points.len() || points.scores.len() != points.points.len() {
            return Err(NerfError::corrupt(
                &ppath,
                "points",
                "points, normals and scores differ in length",
            ));
        }
        check_consistent(dir, &manifest, &model, &baked, &points)?;
        Ok(ObjectAsset {
            manifest,
            model,
            baked,
            points,
        })
    }
}

/// The files of one asset must describe one object: the hash grid's and the baked grid's cube are the manifest's,
/// the baked grid's resolution is the occupancy grid's and its brick size the manifest's `bake_config.brick`, the
/// manifest's AABB lies in its cube, and the points lie in the cube. A file copied in from another asset (its cube
/// or size differs) is refused, naming it and the field, instead of tracking with a template of the wrong object.
fn check_consistent(
    dir: &Path,
    manifest: &Manifest,
    model: &NerfModel,
    baked: &BakedGrid,
    points: &ObjectPoints,
) -> Result<(), NerfError> {
    let mpath = dir.join("manifest.json");
    let (hpath, bpath, ppath) = (dir.join("hashgrid.bin"), dir.join("baked.bin"), dir.join("points.json"));
    let same_cube = |a: &super::field::UnitCube| {
        let tol = 1e-9 * manifest.cube.side.abs().max(1e-6);
        (a.side - manifest.cube.side).abs() <= tol && (0..3).all(|d| (a.lo[d] - manifest.cube.lo[d]).abs() <= tol)
    };
    let cube_str = |c: &super::field::UnitCube| format!("lo {:?}, side {}", c.lo, c.side);
    for (path, cube) in [(&hpath, &model.cube), (&bpath, &baked.cube)] {
        if !same_cube(cube) {
            return Err(NerfError::corrupt(
                path,
                "cube",
                format!(
                    "{} differs from {}'s cube ({}): the file of another asset?",
                    cube_str(cube),
                    mpath.display(),
                    cube_str(&manifest.cube)
                ),
            ));
        }
    }
    if baked.res != model.occ.res {
        return Err(NerfError::corrupt(
            &bpath,
            "res",
            format!(
                "{} differs from the occupancy grid's {} in {}: the file of another asset?",
                baked.res,
                model.occ.res,
                hpath.display()
            ),
        ));
    }
    if baked.brick != manifest.bake_config.brick {
        return Err(NerfError::corrupt(
            &bpath,
            "brick",
            format!(
                "{} differs from {}'s bake_config.brick {}",
                baked.brick,
                mpath.display(),
                manifest.bake_config.brick
            ),
        ));
    }
    let c = &manifest.cube;
    let inside = |p: [f64; 3], slack: f64| (0..3).all(|d| p[d] >= c.lo[d] - slack && p[d] <= c.lo[d] + c.side + slack);
    if !(inside(manifest.aabb_min, 1e-9) && inside(manifest.aabb_max, 1e-9)) {
        return Err(NerfError::corrupt(
            &mpath,
            "aabb_min/aabb_max",
            format!("the object's box does not lie in its cube ({})", cube_str(c)),
        ));
    }
    // a point may sit a little outside the AABB (the NeRF's surface), never outside the cube
    if let Some((i, p)) = points
        .points
        .iter()
        .enumerate()
        .find(|(_, p)| !inside(**p, 1e-4 * c.side))
    {
        return Err(NerfError::corrupt(
            &ppath,
            format!("points[{i}]"),
            format!(
                "{p:?} lies outside {}'s cube ({}): the points of another object?",
                mpath.display(),
                cube_str(c)
            ),
        ));
    }
    Ok(())
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::nerf::{synthetic, train};

    pub(crate) fn manifest_for(model: &NerfModel, report: &TrainReport, diameter_m: f64) -> Manifest {
        Manifest {
            format_version: FORMAT_VERSION,
            object: "test_box".into(),
            mesh_sha256: "0".repeat(64),
            aabb_min: synthetic::HALF.map(|h| -h),
            aabb_max: synthetic::HALF,
            diameter_m,
            cube: model.cube,
            train_config: TrainConfig::default(),
            bake_config: BakeConfig::default(),
            points_config: PointsConfig::default(),
            train_report: report.clone(),
            eval: serde_json::json!({"note": "test"}),
            scale: 1.0,
        }
    }

    fn tiny_asset() -> ObjectAsset {
        let v = synthetic::views(4, 24, 0.35, 0.0);
        let cfg = TrainConfig {
            hash: HashConfig {
                levels: 3,
                features: 2,
                log2_table: 10,
                base_res: 4,
                max_res: 16,
            },
            hidden: vec![8],
            steps: 3,
            rays_per_step: 64,
            occ_res: 8,
            ..TrainConfig::default()
        };
        let h = synthetic::HALF;
        let (model, report) = train(&v, h.map(|x| -x), h, &cfg, &mut |_| {}).unwrap();
        let baked = BakedGrid::bake(
            &model,
            &BakeConfig {
                alpha_threshold: 0.0,
                ..BakeConfig::default()
            },
        );
        let points = ObjectPoints {
            points: vec![[0.0, 0.01, 0.02]],
            normals: vec![[1.0, 0.0, 0.0]],
            scores: vec![0.5],
        };
        ObjectAsset {
            manifest: manifest_for(&model, &report, 0.1),
            model,
            baked,
            points,
        }
    }

    /// Rewrites the asset in `dir` in the layout of format 1.
    fn write_as_format_1(dir: &Path) {
        let with_version = |h: &serde_json::Value| {
            let mut h = h.clone();
            h["format_version"] = json!(1);
            h
        };
        let hp = dir.join("hashgrid.bin");
        let hb = blob::read(&hp, "hashgrid").unwrap();
        let arrays: Vec<&[u8]> = (0..hb.len()).map(|i| hb.array(i)).collect();
        blob::write_v1(&hp, "hashgrid", &with_version(&hb.header), &arrays);
        let bp = dir.join("baked.bin");
        let bb = blob::read(&bp, "baked").unwrap();
        let verts = bb.array(1);
        let dens: Vec<f32> = verts
            .chunks_exact(4)
            .map(|v| crate::nerf::bake::dequantize_s(v[0] as f32))
            .collect();
        let rgb: Vec<u8> = verts.chunks_exact(4).flat_map(|v| [v[1], v[2], v[3]]).collect();
        let mut h = with_version(&bb.header);
        for k in ["vertex", "s_lo", "s_max"] {
            h.as_object_mut().unwrap().remove(k);
        }
        blob::write_v1(&bp, "baked", &h, &[bb.array(0), &blob::f32_bytes(&dens), &rgb]);
        let mp = dir.join("manifest.json");
        let m: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&mp).unwrap()).unwrap();
        std::fs::write(&mp, serde_json::to_string(&with_version(&m)).unwrap()).unwrap();
    }

    #[test]
    fn save_points_rewrites_points_and_manifest_only() {
        let dir = tempfile::tempdir().unwrap();
        let mut a = tiny_asset();
        a.save(dir.path()).unwrap();
        // Mark the grids on disk: save_points must not rewrite them.
        for f in ["baked.bin", "hashgrid.bin"] {
            std::fs::write(dir.path().join(f), b"left alone").unwrap();
        }
        a.points.points[0] = [0.03, -0.01, 0.0];
        a.manifest.diameter_m = 0.25;
        a.save_points(dir.path()).unwrap();
        for f in ["baked.bin", "hashgrid.bin"] {
            assert_eq!(
                std::fs::read(dir.path().join(f)).unwrap(),
                b"left alone",
                "{f} was rewritten"
            );
        }
        let text = std::fs::read_to_string(dir.path().join("points.json")).unwrap();
        assert!(text.contains("0.03"), "points.json has the new points");
        let m: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.path().join("manifest.json")).unwrap()).unwrap();
        assert_eq!(m["diameter_m"], json!(0.25));
    }

    #[test]
    fn files_that_disagree_with_the_manifest_are_refused_naming_file_and_field() {
        let base = tiny_asset();
        let case = |f: &dyn Fn(&mut ObjectAsset)| {
            let dir = tempfile::tempdir().unwrap();
            let mut a = base.clone();
            f(&mut a);
            a.save(dir.path()).unwrap();
            match ObjectAsset::load(dir.path()).unwrap_err() {
                NerfError::Corrupt { path, field, .. } => {
                    (path.file_name().unwrap().to_string_lossy().into_owned(), field)
                }
                e => panic!("{e}"),
            }
        };
        // a baked grid of another object (another cube) under this manifest
        assert_eq!(case(&|a| a.baked.cube.side *= 1.2), ("baked.bin".into(), "cube".into()));
        assert_eq!(
            case(&|a| a.baked.cube.lo[1] += 0.01),
            ("baked.bin".into(), "cube".into())
        );
        assert_eq!(
            case(&|a| a.model.cube.side *= 0.9),
            ("hashgrid.bin".into(), "cube".into())
        );
        assert_eq!(
            case(&|a| a.manifest.bake_config.brick = a.baked.brick * 2),
            ("baked.bin".into(), "brick".into())
        );
        assert_eq!(
            case(&|a| a.points.points[0] = [5.0, 0.0, 0.0]),
            ("points.json".into(), "points[0]".into())
        );
        assert_eq!(
            case(&|a| a.manifest.aabb_max[2] += 1.0),
            ("manifest.json".into(), "aabb_min/aabb_max".into())
        );
    }

    #[test]
    fn round_trips_and_refuses_corrupt_or_newer_files() {
        let dir = tempfile::tempdir().unwrap();
        let a = tiny_asset();
        assert!(a.baked.n_bricks() > 0);
        a.save(dir.path()).unwrap();
        let b = ObjectAsset::load(dir.path()).unwrap();
        assert!(b.baked == a.baked, "baked differs after the round trip");
        assert!(b.manifest == a.manifest, "manifest differs after the round trip");
        assert!(
            b.model.field.enc.params == a.model.field.enc.params,
            "enc params differ"
        );

        // A flipped byte in the baked grid.
        let bp = dir.path().join("baked.bin");
        let mut bytes = std::fs::read(&bp).unwrap();
        let mid = bytes.len() / 2;
        bytes[mid] ^= 0x40;
        std::fs::write(&bp, &bytes).unwrap();
        let err = ObjectAsset::load(dir.path()).unwrap_err();
        assert!(
            matches!(&err, NerfError::Corrupt { field, .. } if field == "checksum"),
            "{err}"
        );
        assert!(err.to_string().contains("baked.bin"), "{err}");
        // Truncated hash grid.
        a.save(dir.path()).unwrap();
        let hp = dir.path().join("hashgrid.bin");
        let bytes = std::fs::read(&hp).unwrap();
        std::fs::write(&hp, &bytes[..bytes.len() - 100]).unwrap();
        assert!(matches!(ObjectAsset::load(dir.path()), Err(NerfError::Corrupt { .. })));
        // A newer manifest version.
        a.save(dir.path()).unwrap();
        let mut newer = a.clone();
        newer.manifest.format_version = FORMAT_VERSION + 1;
        newer.save_manifest(dir.path()).unwrap();
        let err = ObjectAsset::load(dir.path()).unwrap_err();
        assert!(
            matches!(err, NerfError::NewerVersion { found, .. } if found == FORMAT_VERSION + 1),
            "{err}"
        );
        // A format-1 asset (f32 density + separate colour, byte-wise checksums) still loads, to the same grid.
        a.save(dir.path()).unwrap();
        write_as_format_1(dir.path());
        let old = ObjectAsset::load(dir.path()).unwrap();
        assert!(old.baked == a.baked, "a format-1 baked grid loads differently");
        assert!(old.model.field.mlp.params == a.model.field.mlp.params);
        assert_eq!(old.manifest.format_version, 1);
        // Garbage manifest.
        std::fs::write(dir.path().join("manifest.json"), "{ not json").unwrap();
        assert!(matches!(ObjectAsset::load(dir.path()), Err(NerfError::Corrupt { .. })));
        // Missing directory.
        assert!(matches!(
            ObjectAsset::load(&dir.path().join("nope")),
            Err(NerfError::Io { .. })
        ));
    }

    #[test]
    fn scale_defaults_to_one_and_is_checked() {
        let dir = tempfile::tempdir().unwrap();
        let mut a = tiny_asset();
        a.manifest.scale = 1.0012;
        a.save(dir.path()).unwrap();
        assert_eq!(ObjectAsset::load(dir.path()).unwrap().manifest.scale, 1.0012);
        // a manifest written before the field existed reads as scale 1
        let mpath = dir.path().join("manifest.json");
        let mut raw: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&mpath).unwrap()).unwrap();
        raw.as_object_mut().unwrap().remove("scale");
        std::fs::write(&mpath, raw.to_string()).unwrap();
        assert_eq!(ObjectAsset::load(dir.path()).unwrap().manifest.scale, 1.0);
        // an implausible one is refused, naming the file and the field
        for bad in [0.0, -1.0, 3.0] {
            raw["scale"] = serde_json::json!(bad);
            std::fs::write(&mpath, raw.to_string()).unwrap();
            let err = ObjectAsset::load(dir.path()).unwrap_err();
            assert!(
                matches!(&err, NerfError::Corrupt { field, .. } if field == "scale"),
                "{err}"
            );
            assert!(err.to_string().contains("manifest.json"), "{err}");
        }
        // the manifest is replaced whole: no temporary file is left behind
        a.save_manifest(dir.path()).unwrap();
        assert!(!dir.path().join("manifest.json.tmp").exists());
    }
}
