//! YCB object models: `points.xyz` (the evaluation points, frame Y), the google_16k `textured.obj` meshes
//! (frame G, converted once at load time to Y with `models/model_frames.json`), glTF meshes, and diameters.
//!
//! Frames (../DESIGN.md): p_Y = p_G − t_G_minus_Y (a pure translation, not valid for 036_wood_block);
//! p_B = p_Y − c (BOP models, re-centred on the bbox centre of points.xyz). Diameters are the BOP values when the
//! object is known, otherwise the maximum pairwise distance of the points — never a sphere fit.

use crate::error::{DatasetError, Result};
use nalgebra::{Point3, Vector3};
use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// The YCB-Video objects treated as symmetric by the YCB-Video papers (PoseCNN, Xiang et al. RSS 2018; DenseFusion)
/// and their toolbox: where a table reports ADD(-S), these are scored by ADD-S and the others by ADD. The five
/// objects of the PixTrack table are not among them.
pub const YCBV_SYMMETRIC: [&str; 5] = [
    "024_bowl",
    "036_wood_block",
    "051_large_clamp",
    "052_extra_large_clamp",
    "061_foam_brick",
];

/// Whether `object` is one of [`YCBV_SYMMETRIC`].
pub fn is_symmetric(object: &str) -> bool {
    YCBV_SYMMETRIC.contains(&object)
}

/// The model frame a mesh's coordinates are in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub enum ModelFrame {
    /// google_16k `textured.obj` frame.
    G,
    /// YCB-Video model frame (points.xyz, GT poses): the frame used everywhere inside the project.
    Y,
    /// BOP ycbv model frame.
    B,
}

/// One object's entry of `model_frames.json`.
#[derive(Debug, Clone, Deserialize)]
pub struct ObjectFrames {
    /// BOP ycbv object id (= YCB-Video class index).
    pub bop_obj_id: u32,
    /// `t` of p_Y = p_G − t, metres.
    #[serde(rename = "t_G_minus_Y_m")]
    pub t_g_minus_y_m: [f64; 3],
    /// `c` of p_B = p_Y − c, metres (bbox centre of points.xyz).
    #[serde(rename = "c_Y_bbox_center_m(points.xyz)")]
    pub c_y_bbox_center_m: [f64; 3],
    /// BOP diameter, millimetres.
    pub bop_diameter_mm: f64,
    /// Whether the pure-translation G→Y map holds (false for 036_wood_block).
    #[serde(default = "default_true", rename = "usable_G_to_Y")]
    pub usable_g_to_y: bool,
}

fn default_true() -> bool {
    true
}

/// `models/model_frames.json`: frame offsets and diameters per object.
#[derive(Debug, Clone)]
pub struct ModelFrames {
    path: PathBuf,
    objects: BTreeMap<String, ObjectFrames>,
}

impl ModelFrames {
    /// Loads `model_frames.json` (keys starting with `_` are documentation and skipped).
    pub fn load(path: &Path) -> Result<Self> {
        let raw: BTreeMap<String, serde_json::Value> = crate::error::read_json(path)?;
        let mut objects = BTreeMap::new();
        for (name, v) in raw {
            if name.starts_with('_') {
                continue;
            }
            let of: ObjectFrames = serde_json::from_value(v)
                .map_err(|e| DatasetError::invalid(path, name.clone(), format!("bad entry: {e}")))?;
            objects.insert(name, of);
        }
        Ok(ModelFrames {
            path: path.to_path_buf(),
            objects,
        })
    }

    /// The entry of one object, or an error naming the file.
    pub fn get(&self, object: &str) -> Result<&ObjectFrames> {
        self.objects
            .get(object)
            .ok_or_else(|| DatasetError::not_found(&self.path, format!("object {object}")))
    }

    /// The object name of a BOP object id.
    pub fn name_of_bop_id(&self, obj_id: u32) -> Option<&str> {
        self.objects
            .iter()
            .find(|(_, o)| o.bop_obj_id == obj_id)
            .map(|(n, _)| n.as_str())
    }

    /// All object names, sorted.
    pub fn names(&self) -> Vec<&str> {
        self.objects.keys().map(|s| s.as_str()).collect()
    }
}

/// Reads `points.xyz`: one `x y z` line per point, metres.
pub fn read_points_xyz(path: &Path) -> Result<Vec<Point3<f64>>> {
    let text = crate::error::read_text(path)?;
    let mut pts = Vec::new();
    for (i, line) in text.lines().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        let v: Vec<f64> = line.split_whitespace().filter_map(|s| s.parse().ok()).collect();
        if v.len() != 3 || !v.iter().all(|x| x.is_finite()) {
            return Err(DatasetError::invalid(
                path,
                format!("line {}", i + 1),
                "expected three finite numbers `x y z`",
            ));
        }
        pts.push(Point3::new(v[0], v[1], v[2]));
    }
    if pts.is_empty() {
        return Err(DatasetError::invalid(path, "points", "file holds no point"));
    }
    Ok(pts)
}

/// Maximum pairwise distance (the diameter definition of BOP and YCB-Video), same unit as the points.
pub fn max_pairwise_distance(points: &[Point3<f64>]) -> f64 {
    let mut best2 = 0.0f64;
    for (i, a) in points.iter().enumerate() {
        for b in &points[i + 1..] {
            best2 = best2.max((a - b).norm_squared());
        }
    }
    best2.sqrt()
}

/// A triangle mesh with optional per-vertex normals and UVs and a texture image path.
#[derive(Debug, Clone)]
pub struct Mesh {
    /// Vertex positions, metres, in `frame`.
    pub positions: Vec<Point3<f32>>,
    /// Per-vertex normals (empty when the file has none).
    pub normals: Vec<Vector3<f32>>,
    /// Per-vertex texture coordinates (empty when the file has none).
    pub uvs: Vec<[f32; 2]>,
    /// Triangles as vertex indices.
    pub triangles: Vec<[u32; 3]>,
    /// The diffuse texture image, when the material names one.
    pub texture: Option<PathBuf>,
    /// The frame the positions are in.
    pub frame: ModelFrame,
}

impl Mesh {
    /// Translates every vertex by `-t` (used for p_Y = p_G − t and p_B = p_Y − c).
    pub fn translate_neg(&mut self, t: [f64; 3], to: ModelFrame) {
        let t = Vector3::new(t[0] as f32, t[1] as f32, t[2] as f32);
        for p in &mut self.positions {
            *p -= t;
        }
        self.frame = to;
    }

    /// A mesh with nothing in it yet, in `frame`.
    pub fn empty(frame: ModelFrame) -> Self {
        Mesh {
            positions: vec![],
            normals: vec![],
            uvs: vec![],
            triangles: vec![],
            texture: None,
            frame,
        }
    }

    /// Drops normals or UVs that do not cover every vertex (a file may give them for some parts only).
    fn drop_partial_attributes(&mut self) {
        if self.normals.len() != self.positions.len() {
            self.normals.clear();
        }
        if self.uvs.len() != self.positions.len() {
            self.uvs.clear();
        }
    }

    /// Axis-aligned bounding box `(min, max)` of the vertices.
    pub fn aabb(&self) -> (Point3<f32>, Point3<f32>) {
        let mut lo = Point3::new(f32::INFINITY, f32::INFINITY, f32::INFINITY);
        let mut hi = Point3::new(f32::NEG_INFINITY, f32::NEG_INFINITY, f32::NEG_INFINITY);
        for p in &self.positions {
            lo = lo.inf(p);
            hi = hi.sup(p);
        }
        (lo, hi)
    }
}

/// Reads an OBJ (+ MTL) with tobj: triangulated, one index per vertex. Positions stay in the file's frame
/// (`frame` says which it is).
pub fn read_obj(path: &Path, frame: ModelFrame) -> Result<Mesh> {
    if !path.is_file() {
        return Err(DatasetError::not_found(path, "mesh file"));
    }
    let opts = tobj::LoadOptions {
        triangulate: true,
        single_index: true,
        ..Default::default()
    };
    let (models, materials) =
        tobj::load_obj(path, &opts).map_err(|e| DatasetError::invalid(path, "obj", format!("cannot load: {e}")))?;
    let mut mesh = Mesh::empty(frame);
    let mut material_id = None;
    for m in &models {
        let base = mesh.positions.len() as u32;
        let mm = &m.mesh;
        let nv = mm.positions.len() / 3;
        mesh.positions
            .extend(mm.positions.chunks(3).map(|c| Point3::new(c[0], c[1], c[2])));
        if mm.normals.len() == mm.positions.len() {
            mesh.normals
                .extend(mm.normals.chunks(3).map(|c| Vector3::new(c[0], c[1], c[2])));
        }
        if mm.texcoords.len() / 2 == nv {
            mesh.uvs.extend(mm.texcoords.chunks(2).map(|c| [c[0], c[1]]));
        }
        mesh.triangles
            .extend(mm.indices.chunks(3).map(|c| [base + c[0], base + c[1], base + c[2]]));
        material_id = material_id.or(mm.material_id);
    }
    mesh.drop_partial_attributes();
    if mesh.triangles.is_empty() {
        return Err(DatasetError::invalid(path, "faces", "mesh has no triangle"));
    }
    if let (Ok(mats), Some(id)) = (materials, material_id) {
        if let Some(tex) = mats.get(id).and_then(|m| m.diffuse_texture.clone()) {
            mesh.texture = Some(path.parent().unwrap_or(Path::new(".")).join(tex.trim()));
        }
    }
    Ok(mesh)
}

/// Reads the first mesh primitive(s) of a glTF / GLB file (positions, normals, first UV set, indices).
pub fn read_gltf(path: &Path, frame: ModelFrame) -> Result<Mesh> {
    let (doc, buffers, _) =
        gltf::import(path).map_err(|e| DatasetError::invalid(path, "gltf", format!("cannot load: {e}")))?;
    let mut mesh = Mesh::empty(frame);
    for gm in doc.meshes() {
        for prim in gm.primitives() {
            if prim.mode() != gltf::mesh::Mode::Triangles {
                continue;
            }
            let reader = prim.reader(|b| Some(&buffers[b.index()]));
            let base = mesh.positions.len() as u32;
            let pos: Vec<Point3<f32>> = match reader.read_positions() {
                Some(it) => it.map(|p| Point3::new(p[0], p[1], p[2])).collect(),
                None => continue,
            };
            let n = pos.len() as u32;
            mesh.positions.extend(pos);
            if let Some(it) = reader.read_normals() {
                mesh.normals.extend(it.map(|v| Vector3::new(v[0], v[1], v[2])));
            }
            if let Some(tc) = reader.read_tex_coords(0) {
                mesh.uvs.extend(tc.into_f32());
            }
            match reader.read_indices() {
                Some(idx) => {
                    let idx: Vec<u32> = idx.into_u32().collect();
                    mesh.triangles
                        .extend(idx.chunks_exact(3).map(|c| [base + c[0], base + c[1], base + c[2]]));
                }
                None => mesh
                    .triangles
                    .extend((0..n / 3).map(|i| [base + 3 * i, base + 3 * i + 1, base + 3 * i + 2])),
            }
        }
    }
    mesh.drop_partial_attributes();
    if mesh.triangles.is_empty() {
        return Err(DatasetError::invalid(path, "meshes", "no triangle primitive"));
    }
    Ok(mesh)
}

/// One YCB object as the project uses it: evaluation points and mesh in frame Y, diameter, class id.
#[derive(Debug, Clone)]
pub struct ObjectModel {
    /// Object name (`006_mustard_bottle`).
    pub name: String,
    /// YCB-Video class index / BOP obj id.
    pub class_id: u32,
    /// `points.xyz`, frame Y, metres.
    pub points: Vec<Point3<f64>>,
    /// Diameter, metres (BOP value when known, else max pairwise distance of `points`).
    pub diameter_m: f64,
}

/// Loads `models/<object>/points.xyz` and the diameter from `model_frames.json` when it has the object.
pub fn load_object_model(
    models_dir: &Path,
    object: &str,
    frames: Option<&ModelFrames>,
    class_id: u32,
) -> Result<ObjectModel> {
    let pts_path = models_dir.join(object).join("points.xyz");
    let points = read_points_xyz(&pts_path)?;
    let known = frames.and_then(|f| f.get(object).ok());
    let diameter_m = match known {
        Some(of) => of.bop_diameter_mm / 1000.0,
        None => max_pairwise_distance(&points),
    };
    let class_id = known.map(|o| o.bop_obj_id).unwrap_or(class_id);
    Ok(ObjectModel {
        name: object.to_string(),
        class_id,
        points,
        diameter_m,
    })
}

/// Loads `models/<object>/textured.obj` (google_16k, frame G) and converts it to frame Y.
pub fn load_mesh_y(models_dir: &Path, object: &str, frames: &ModelFrames) -> Result<Mesh> {
    let path = models_dir.join(object).join("textured.obj");
    let of = frames.get(object)?;
    if !of.usable_g_to_y {
        return Err(DatasetError::invalid(
            &frames.path,
            format!("{object}.usable_G_to_Y"),
            "the G→Y map of this object is not a pure translation",
        ));
    }
    let mut mesh = read_obj(&path, ModelFrame::G)?;
    mesh.translate_neg(of.t_g_minus_y_m, ModelFrame::Y);
    Ok(mesh)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn diameter_of_unit_cube_corners() {
        let pts: Vec<Point3<f64>> = (0..8)
            .map(|i| Point3::new((i & 1) as f64, ((i >> 1) & 1) as f64, ((i >> 2) & 1) as f64))
            .collect();
        assert!((max_pairwise_distance(&pts) - 3f64.sqrt()).abs() < 1e-12);
        assert_eq!(max_pairwise_distance(&pts[..1]), 0.0);
    }
}
