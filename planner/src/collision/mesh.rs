//! Meshes as collision geometry: where a URDF's `filename` points, reading STL, OBJ and
//! COLLADA files (the `mesh-loader` crate), scaling, and the convex pieces the world measures.
//!
//! **Pieces.** Each object of a file (an STL is one; each OBJ group `g` / material, each
//! COLLADA geometry instance is one) becomes one piece: the convex hull H of its vertices. The
//! world measures signed distances to H, which is solid: a body wholly inside a closed mesh
//! is a penetration, not a clearance (a triangle-mesh distance would be to the surface and
//! read such a body as clear). For a convex object H is the object itself; for a non-convex
//! one H contains it, so distances are never larger than the mesh's (conservative: a
//! collision is never missed) and [`Piece::hull_excess_m`] says by how much the hull fills in:
//! the largest distance from H's surface to the object. Vendors' collision meshes are mostly
//! convex or split into convex objects; a non-convex one can be split in the file.
//!
//! **Files.** `package://pkg/rest` resolves to `A/rest` for the nearest folder A at or above
//! the URDF's folder that is named `pkg` (the ROS layout `pkg/urdf/x.urdf` +
//! `pkg/meshes/...`); failing that, to `A/pkg/rest` for the nearest such A that contains a
//! folder `pkg` (packages side by side). No `ROS_PACKAGE_PATH` lookup. `file:///abs` is an
//! absolute path; any other `scheme://` is an error; anything else is relative to the URDF's
//! folder. COLLADA `<unit meter>` and node transforms are applied (one transformed node per
//! geometry; see `collada_without_unit`), `<up_axis>` is not (the loader ignores it).

use std::ops::Range;
use std::path::{Component, Path, PathBuf};

use nalgebra::{Point3, Vector3};
use parry3d::math::Vec3;
use parry3d::query::PointQuery;
use parry3d::shape::{ConvexPolyhedron, SharedShape, TriMesh};
use shared::embedded::{FileRef, Source};

use super::error::MeshError;

/// A triangle mesh in metres, with its convex pieces.
#[derive(Debug, Clone)]
pub struct Mesh {
    /// Where it came from (for messages).
    pub source: String,
    /// Vertices (m, scaled), in the mesh frame.
    pub vertices: Vec<Point3<f64>>,
    /// Triangles: indices into `vertices`.
    pub triangles: Vec<[u32; 3]>,
    /// One convex piece per object of the file.
    pub pieces: Vec<Piece>,
}

/// One object of a mesh and its convex hull.
#[derive(Debug, Clone)]
pub struct Piece {
    /// The object's name in the file (or its index).
    pub name: String,
    /// Its triangles (a range of [`Mesh::triangles`]).
    pub triangles: Range<usize>,
    /// The convex hull as a parry shape (mesh frame).
    pub hull: SharedShape,
    /// The hull's faces as planes n·x ≤ d (n the outward unit normal, d in m).
    pub planes: Vec<(Vector3<f64>, f64)>,
    /// How far the hull fills in (m): the largest distance from a point of the hull's surface
    /// to the object, sampled at each hull face's centroid and edge midpoints (a lower bound).
    /// 0 (to f32 rounding) for a convex object.
    pub hull_excess_m: f64,
}

impl Mesh {
    /// Reads an STL, OBJ or COLLADA file and scales it (coordinates × `scale` are metres).
    pub fn load(file: &FileRef, scale: [f64; 3]) -> Result<Mesh, MeshError> {
        if !scale.iter().all(|s| s.is_finite() && *s != 0.0) {
            return Err(MeshError::DegenerateScale { scale });
        }
        let ext = file.path.extension().and_then(|e| e.to_str()).unwrap_or("").to_string();
        if !matches!(ext.to_ascii_lowercase().as_str(), "stl" | "obj" | "dae") {
            return Err(MeshError::UnknownFormat { extension: ext });
        }
        let bytes = file.read_bytes().map_err(|reason| MeshError::Unreadable { reason })?;
        let (bytes, scale) = if ext.eq_ignore_ascii_case("dae") {
            let (b, unit) = collada_without_unit(&bytes)?;
            (b, scale.map(|s| s * unit))
        } else {
            (bytes, scale)
        };
        // OBJ material libraries are not needed for collision: do not read them.
        let no_mtl = |_: &Path| -> std::io::Result<Vec<u8>> { Err(std::io::Error::other("not read")) };
        let scene = mesh_loader::Loader::default()
            .load_from_slice_with_reader(&bytes, &file.path, no_mtl)
            .map_err(|e| MeshError::Rejected { reason: e.to_string() })?;
        let mut vertices = Vec::new();
        let mut triangles = Vec::new();
        let mut objects = Vec::new();
        for (k, m) in scene.meshes.iter().enumerate() {
            if m.faces.is_empty() {
                continue;
            }
            let base = vertices.len() as u32;
            for (t, f) in m.faces.iter().enumerate() {
                if let Some(&index) = f.iter().find(|&&i| i as usize >= m.vertices.len()) {
                    return Err(MeshError::BadIndex { triangle: triangles.len() + t, index, vertices: m.vertices.len() });
                }
            }
            vertices.extend(
                m.vertices.iter().map(|v| Point3::new(v[0] as f64 * scale[0], v[1] as f64 * scale[1], v[2] as f64 * scale[2])),
            );
            let start = triangles.len();
            triangles.extend(m.faces.iter().map(|f| [f[0] + base, f[1] + base, f[2] + base]));
            let name = if m.name.is_empty() { format!("#{k}") } else { m.name.clone() };
            objects.push((name, start..triangles.len()));
        }
        Mesh::from_parts(file.display(), vertices, triangles, objects)
    }

    /// A mesh from its parts: `objects` name ranges of `triangles`, one convex piece each.
    pub fn from_parts(
        source: String,
        vertices: Vec<Point3<f64>>,
        triangles: Vec<[u32; 3]>,
        objects: Vec<(String, Range<usize>)>,
    ) -> Result<Mesh, MeshError> {
        if triangles.is_empty() || objects.iter().all(|(_, r)| r.is_empty()) {
            return Err(MeshError::Empty);
        }
        if let Some(vertex) = vertices.iter().position(|v| !v.iter().all(|c| c.is_finite())) {
            return Err(MeshError::NonFinite { vertex });
        }
        for (t, f) in triangles.iter().enumerate() {
            if let Some(&index) = f.iter().find(|&&i| i as usize >= vertices.len()) {
                return Err(MeshError::BadIndex { triangle: t, index, vertices: vertices.len() });
            }
        }
        let mut pieces = Vec::new();
        for (name, range) in objects {
            if range.is_empty() {
                continue;
            }
            let tris = &triangles[range.clone()];
            pieces.push(hull_piece(name, range.clone(), &vertices, tris)?);
        }
        Ok(Mesh { source, vertices, triangles, pieces })
    }

    /// Every vertex index used by the triangles of `piece`.
    pub fn piece_points<'m>(&'m self, piece: &'m Piece) -> impl Iterator<Item = Point3<f64>> + 'm {
        self.triangles[piece.triangles.clone()].iter().flatten().map(|&i| self.vertices[i as usize])
    }

    /// The largest [`Piece::hull_excess_m`].
    pub fn hull_excess_m(&self) -> f64 {
        self.pieces.iter().map(|p| p.hull_excess_m).fold(0.0, f64::max)
    }
}

fn hull_piece(name: String, range: Range<usize>, vertices: &[Point3<f64>], tris: &[[u32; 3]]) -> Result<Piece, MeshError> {
    let mut used: Vec<u32> = tris.iter().flatten().copied().collect();
    used.sort_unstable();
    used.dedup();
    let pts: Vec<Point3<f64>> = used.iter().map(|&i| vertices[i as usize]).collect();
    let flat = || MeshError::Flat { object: name.clone() };
    let (lo, hi) = bounds(&pts);
    let diag = (hi - lo).norm();
    let f32s: Vec<Vec3> = pts.iter().map(|p| Vec3::new(p.x as f32, p.y as f32, p.z as f32)).collect();
    let (hv, hi_idx) = parry3d::transformation::try_convex_hull(&f32s).map_err(|_| flat())?;
    let hv64: Vec<Point3<f64>> = hv.iter().map(|v| Point3::new(v.x as f64, v.y as f64, v.z as f64)).collect();
    let centre = hv64.iter().fold(Vector3::zeros(), |a, p| a + p.coords) / hv64.len().max(1) as f64;
    let mut planes = Vec::with_capacity(hi_idx.len());
    let (mut volume, mut area) = (0.0, 0.0);
    for f in &hi_idx {
        let [a, b, c] = f.map(|i| hv64[i as usize]);
        let n = (b - a).cross(&(c - a));
        let Some(mut n) = n.try_normalize(1e-300) else { continue };
        if n.dot(&(a.coords - centre)) < 0.0 {
            n = -n; // outward
        }
        let d = n.dot(&a.coords);
        let twice_area = (b - a).cross(&(c - a)).norm();
        volume += twice_area * (d - n.dot(&centre)) / 6.0;
        area += twice_area / 2.0;
        planes.push((n, d));
    }
    // A slab of thickness t has volume/area ≈ t/2: flat when t < 1e-6 of the size.
    if !(diag > 0.0) || planes.len() < 4 || volume <= 0.5e-6 * diag * area {
        return Err(flat());
    }
    let hull = ConvexPolyhedron::from_convex_mesh(hv, &hi_idx).ok_or_else(flat)?;
    // How far the hull fills in: distances from points of the hull's faces to the object's
    // surface (hull points are on the object or outside it, so that is the distance to the
    // object). 0 when the object is convex.
    let tri_v: Vec<Vec3> = vertices.iter().map(|p| Vec3::new(p.x as f32, p.y as f32, p.z as f32)).collect();
    let surface =
        TriMesh::new(tri_v, tris.to_vec()).map_err(|e| MeshError::Rejected { reason: format!("object '{name}': {e}") })?;
    // Samples: each hull face's centroid and edge midpoints (its vertices are the object's).
    let mut excess = 0.0f64;
    for f in &hi_idx {
        let [a, b, c] = f.map(|i| hv64[i as usize].coords);
        for p in [(a + b + c) / 3.0, (a + b) / 2.0, (b + c) / 2.0, (c + a) / 2.0] {
            let pt = Vec3::new(p.x as f32, p.y as f32, p.z as f32);
            let proj = surface.project_local_point(pt, false);
            excess = excess.max((proj.point - pt).length() as f64);
        }
    }
    Ok(Piece { name, triangles: range, hull: SharedShape::new(hull), planes, hull_excess_m: excess.max(0.0) })
}

/// mesh-loader 0.1.13 applies a COLLADA file's `<unit meter>` as a transform of the scene
/// root composed in the wrong order with the nodes' own (child·parent where parent·child is
/// right): node translations stay in file units. So the unit is read here, the loader gets
/// the file with `meter="1"`, and the caller scales the result. A geometry under two or more
/// transformed nodes, where the order matters as well, is refused rather than loaded wrong.
fn collada_without_unit(bytes: &[u8]) -> Result<(Vec<u8>, f64), MeshError> {
    let rejected = |reason: String| MeshError::Rejected { reason };
    let text = std::str::from_utf8(bytes).map_err(|e| rejected(format!("not UTF-8 text: {e}")))?;
    let doc = roxmltree::Document::parse(text).map_err(|e| rejected(e.to_string()))?;
    for g in doc.descendants().filter(|n| n.has_tag_name("instance_geometry")) {
        let moved: Vec<&str> = g
            .ancestors()
            .filter(|n| {
                n.has_tag_name("node")
                    && n.children().any(|c| {
                        c.is_element()
                            && matches!(c.tag_name().name(), "matrix" | "translate" | "rotate" | "scale" | "lookat" | "skew")
                    })
            })
            .map(|n| n.attribute("id").or(n.attribute("name")).unwrap_or("?"))
            .collect();
        if moved.len() >= 2 {
            return Err(rejected(format!(
                "geometry under nested node transforms ({}): the loader composes them in the wrong order; flatten the scene",
                moved.join(" in ")
            )));
        }
    }
    let unit = doc
        .root_element()
        .children()
        .find(|n| n.has_tag_name("asset"))
        .and_then(|a| a.children().find(|n| n.has_tag_name("unit")))
        .and_then(|u| u.attribute_node("meter"));
    let Some(unit) = unit else { return Ok((bytes.to_vec(), 1.0)) };
    let meter: f64 =
        unit.value().trim().parse().map_err(|_| rejected(format!("<unit meter=\"{}\"> is not a number", unit.value())))?;
    if !(meter.is_finite() && meter > 0.0) {
        return Err(rejected(format!("<unit meter=\"{meter}\"> must be positive")));
    }
    let r = unit.range_value();
    Ok(([&bytes[..r.start], b"1", &bytes[r.end..]].concat(), meter))
}

/// Axis-aligned bounds of points.
pub(super) fn bounds(pts: &[Point3<f64>]) -> (Point3<f64>, Point3<f64>) {
    let mut lo = Point3::new(f64::INFINITY, f64::INFINITY, f64::INFINITY);
    let mut hi = -lo;
    for p in pts {
        for k in 0..3 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    (lo, hi)
}

/// Where a URDF's mesh `filename` points (rules in the module doc).
pub fn resolve(urdf: &FileRef, filename: &str) -> Result<FileRef, MeshError> {
    if let Some(rest) = filename.strip_prefix("package://") {
        let (package, inner) = rest.split_once('/').unwrap_or((rest, ""));
        let dir = lexical(&absolute(urdf).path);
        let dir = dir.parent().unwrap_or(Path::new(""));
        let at = |p: PathBuf| FileRef { source: urdf.source.clone(), path: p };
        if let Some(a) = dir.ancestors().find(|a| a.file_name().is_some_and(|n| n == package)) {
            return Ok(at(a.join(inner)));
        }
        if let Some(a) = dir.ancestors().find(|a| at(a.join(package)).is_dir()) {
            return Ok(at(a.join(package).join(inner)));
        }
        return Err(MeshError::PackageNotFound { package: package.to_string(), from: dir.display().to_string() });
    }
    if let Some(path) = filename.strip_prefix("file://") {
        return Ok(FileRef::disk(path));
    }
    if let Some((scheme, _)) = filename.split_once("://") {
        return Err(MeshError::UnsupportedUri { scheme: scheme.to_string() });
    }
    Ok(urdf.relative(filename))
}

/// Disk paths made absolute (so the search can climb above the working directory).
fn absolute(f: &FileRef) -> FileRef {
    match f.source {
        Source::Disk => FileRef::disk(std::path::absolute(&f.path).unwrap_or_else(|_| f.path.clone())),
        Source::Embedded => f.clone(),
    }
}

/// `a/b/../c` → `a/c`, lexically (leading `..` of a relative path stay).
fn lexical(p: &Path) -> PathBuf {
    let mut out: Vec<Component<'_>> = Vec::new();
    for c in p.components() {
        match c {
            Component::CurDir => {}
            Component::ParentDir => match out.last() {
                Some(Component::Normal(_)) => {
                    out.pop();
                }
                Some(Component::RootDir | Component::Prefix(_)) => {}
                _ => out.push(c),
            },
            _ => out.push(c),
        }
    }
    out.iter().collect()
}
