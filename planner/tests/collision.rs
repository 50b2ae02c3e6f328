//! The collision world (`planner::collision`) on meshes, checked against independent
//! references:
//! - a vendor-style robot whose links carry only mesh collision geometry (tests/data/mesh_robot:
//!   binary and ASCII STL, OBJ, COLLADA in mm with a node transform; `package://` and relative
//!   paths; a URDF scale) loads with a body for every link, and its signed distances agree with
//!   the same robot built from the primitives the meshes tessellate, within the tessellation
//!   error r(1 − cos(π/n)) of each inscribed n-gon prism;
//! - a body inside a closed mesh is a penetration (a parry triangle mesh, built here, would
//!   call it clear);
//! - sphere sets of meshes contain every vertex and every point of every triangle (and the
//!   checker catches a sphere taken away); `planner spheres --urdf` covers mesh links;
//! - every collision element the world cannot represent is an error naming link and file;
//! - a plan around mesh obstacles is collision-free by parry distances computed here from the
//!   mesh files read here, and an unavoidable mesh obstacle is named in the failure.

use std::path::{Path, PathBuf};

use nalgebra::{Point3, Vector3};
use parry3d::math::{Pose as PPose, Rot3, Vec3};
use parry3d::shape::{Ball, ConvexPolyhedron, Cuboid, Cylinder, Shape as PShape, TriMesh};
use planner::collision::spheres::{self, Sphere, SphereSet};
use planner::collision::{
    CollisionConfig, CollisionModel, Geometry, Mesh, Obstacle, ObstacleConfig, ObstacleShape, Placement, resolve_mesh_file,
    robot_elements,
};
use planner::pathcon::{plan, scenario::Scenario};
use shared::config::Cell;
use shared::embedded::FileRef;
use shared::kinematics::{RobotModel, Shape};
use shared::math::{Pose, pose_from_xyz_rpy};

fn data(p: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data").join(p)
}

fn repo(p: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..").join(p)
}

/// A seeded xorshift in [0, 1).
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
}

fn world(cell: &str, obstacles: &[ObstacleConfig]) -> (Cell, CollisionModel) {
    let f = FileRef::disk(data(cell));
    let cell = Cell::load(&f).unwrap_or_else(|e| panic!("{e}"));
    let obs = Obstacle::from_configs(obstacles, &f).unwrap_or_else(|e| panic!("{e}"));
    let w = CollisionModel::build(&cell.ensemble, &cell.config, &f, &obs, &CollisionConfig::default(), &[])
        .unwrap_or_else(|e| panic!("{e}"));
    (cell, w)
}

/// Signed distance of every checked pair at q (one shape per body here).
fn pair_distances(cell: &Cell, w: &CollisionModel, q: &[f64]) -> Vec<f64> {
    let e = &cell.ensemble;
    let mut s = e.scratch();
    e.update(q, &mut s).unwrap();
    let mut pl = Placement::default();
    w.place(e, &s, &mut pl);
    let mut out = Vec::new();
    w.contacts(&pl, 10.0, &mut out);
    w.pairs
        .iter()
        .map(|&(a, b)| {
            let d: Vec<f64> = out.iter().filter(|c| (c.a, c.b) == (a, b)).map(|c| c.dist).collect();
            assert_eq!(d.len(), 1, "{} – {}", w.bodies[a].name, w.bodies[b].name);
            d[0]
        })
        .collect()
}

/// The obstacle of both worlds: the base mesh at half its x and y size, and the box it is.
fn obstacles(mesh: bool) -> Vec<ObstacleConfig> {
    let (shape, z) = if mesh {
        (ObstacleShape::Mesh { file: "mesh_robot/meshes/base.stl".into(), scale: [0.5, 0.5, 1.0] }, 0.3)
    } else {
        (ObstacleShape::Box { size: [0.2, 0.15, 0.1] }, 0.35) // the STL spans z 0..0.1
    };
    vec![ObstacleConfig { name: "block".into(), frame: "world".into(), xyz: [0.35, 0.0, z], rpy: [0.0, 0.0, 0.4], shape }]
}

#[test]
fn a_mesh_only_robot_has_a_body_per_link_and_the_distances_of_its_primitives() {
    let (cm, wm) = world("mesh_cell.toml", &obstacles(true));
    let (cp, wp) = world("primitive_cell.toml", &obstacles(false));
    let names = |w: &CollisionModel| w.bodies.iter().map(|b| b.name.clone()).collect::<Vec<_>>();
    assert_eq!(names(&wm), ["robot/base", "robot/link1", "robot/link2", "robot/tool", "obstacle/block"]);
    assert_eq!(names(&wm), names(&wp));
    assert_eq!(wm.pairs, wp.pairs);
    assert!(wm.unattached.is_empty());
    // The COLLADA box is in mm and moved +150 mm by its node: 0..0.3 m along x.
    let link2 = wm.bodies[2].elements[0].geometry.as_mesh().unwrap();
    let lo = link2.vertices.iter().fold(f64::INFINITY, |m, v| m.min(v.x));
    let hi = link2.vertices.iter().fold(f64::NEG_INFINITY, |m, v| m.max(v.x));
    assert!(lo.abs() < 1e-6 && (hi - 0.3).abs() < 1e-6, "{lo} {hi}");
    for b in &wm.bodies {
        let m = b.elements[0].geometry.as_mesh().unwrap_or_else(|| panic!("{}: not a mesh", b.name));
        assert_eq!(m.pieces.len(), 1);
        assert!(m.hull_excess_m() < 1e-6, "{}: convex, excess {}", b.name, m.hull_excess_m());
    }
    // Tessellation error of each body: inscribed prisms are inside their cylinders by at most
    // r(1 − cos(π/n)); boxes are exact.
    let eps = |r: f64, n: f64| r * (1.0 - (core::f64::consts::PI / n).cos());
    let tess = [0.0, eps(0.05, 32.0), 0.0, eps(0.03, 16.0), 0.0];
    // Both worlds measure with parry3d 0.31 in f32, whose GJK ends early on a relative gap:
    // here it put the tool 167.96 mm from the block where points sampled on the tool's
    // triangles are 165.74 mm from it (1.3 %), the primitive cylinder 171.34 mm where sampled
    // points are 170.44 mm, and two cylinders 1.8 % apart. So: 2.5 % of the distance, plus
    // 5e-5 m (EPA on penetrations); below 2 cm that is under 0.55 mm, the size of the
    // tessellation errors.
    let tol = |a: f64, b: f64| 5e-5 + 0.025 * a.abs().max(b.abs());
    let mut rng = Rng(0x9e3779b97f4a7c15);
    let (mut apart, mut inside, mut near, mut worst) = (0, 0, 0, 0.0f64);
    for _ in 0..400 {
        let q = [(2.0 * rng.next() - 1.0) * 3.1, (2.0 * rng.next() - 1.0) * 2.6, (2.0 * rng.next() - 1.0) * 3.1];
        let dm = pair_distances(&cm, &wm, &q);
        let dp = pair_distances(&cp, &wp, &q);
        for (k, &(a, b)) in wm.pairs.iter().enumerate() {
            // Inscribed shapes: never closer than the primitives, at most both errors farther.
            let t = tol(dm[k], dp[k]);
            let (lo, hi) = (dp[k] - t, dp[k] + tess[a] + tess[b] + t);
            assert!(
                dm[k] >= lo && dm[k] <= hi,
                "q = {q:?}: {} – {}: mesh {:.6} m, primitives {:.6} m (allowed [{lo:.6}, {hi:.6}])",
                wm.bodies[a].name,
                wm.bodies[b].name,
                dm[k],
                dp[k]
            );
            if dp[k].abs() < 0.02 {
                worst = worst.max((dm[k] - dp[k]).abs()); // near contact, where it matters
                near += 1;
            }
            if dp[k] > 0.0 {
                apart += 1;
            } else {
                inside += 1;
            }
        }
    }
    eprintln!("{apart} pairs apart, {inside} overlapping, {near} within 2 cm: there |mesh − primitive| ≤ {:.3} mm", worst * 1e3);
    assert!(
        apart > 100 && inside > 20 && near > 20,
        "the samples must cover all cases: {apart} apart, {inside} overlapping, {near} near"
    );
}

#[test]
fn a_body_inside_a_closed_mesh_is_a_penetration() {
    // A 1 cm ball on the tool, inside a mesh box (base.stl: 0.4 × 0.3 × 0.1, z from 0): the ball
    // centre is 5 cm below the box's top face, so the signed distance is −(0.05 + 0.01).
    let ball = ObstacleConfig {
        name: "ball".into(),
        frame: "robot/tool".into(),
        xyz: [0.04, 0.0, 0.0],
        rpy: [0.0; 3],
        shape: ObstacleShape::Sphere { radius_m: 0.01 },
    };
    let cage = ObstacleConfig {
        name: "cage".into(),
        frame: "world".into(),
        xyz: [0.34, 0.0, 0.45],
        rpy: [0.0; 3],
        shape: ObstacleShape::Mesh { file: "mesh_robot/meshes/base.stl".into(), scale: [1.0; 3] },
    };
    let (cell, w) = world("mesh_cell.toml", &[ball, cage]);
    let (a, b) = (w.bodies.iter().position(|b| b.name == "obstacle/ball").unwrap(), w.bodies.len() - 1);
    let k = w.pairs.iter().position(|&p| p == (a, b)).unwrap();
    let d = pair_distances(&cell, &w, &[0.0; 3])[k];
    assert!((d + 0.06).abs() < 1e-4, "ball inside the mesh: {d} m, expected −0.06 m");
    // The same mesh as a parry triangle mesh reads the ball as 4 cm clear of its surface.
    let m = Mesh::load(&FileRef::disk(data("mesh_robot/meshes/base.stl")), [1.0; 3]).unwrap();
    let v = m.vertices.iter().map(|p| Vec3::new(p.x as f32, p.y as f32, p.z as f32)).collect();
    let tri = TriMesh::new(v, m.triangles.clone()).unwrap();
    let at = |x: f32, y: f32, z: f32| PPose::from_parts(Vec3::new(x, y, z), Rot3::IDENTITY);
    let surface = parry3d::query::distance(&at(0.34, 0.0, 0.45), &tri, &at(0.34, 0.0, 0.5), &Ball::new(0.01)).unwrap();
    assert!((surface.distance - 0.04).abs() < 1e-5, "{}", surface.distance);
}

/// Barycentric grid points of a triangle (vertices and edges included).
fn triangle_points(a: Point3<f64>, b: Point3<f64>, c: Point3<f64>) -> Vec<Point3<f64>> {
    let g = 10;
    let mut out = Vec::new();
    for i in 0..=g {
        for j in 0..=g - i {
            let (u, v) = (i as f64 / g as f64, j as f64 / g as f64);
            out.push(Point3::from(a.coords * (1.0 - u - v) + b.coords * u + c.coords * v));
        }
    }
    out
}

/// The first point of a mesh element (placed at `origin`) outside every sphere.
fn uncovered(spheres: &[Sphere], origin: &Pose, m: &Mesh) -> Option<Point3<f64>> {
    let inside = |p: &Point3<f64>| spheres.iter().any(|s| (p - Point3::new(s[0], s[1], s[2])).norm() <= s[3] + 1e-12);
    let mut pts: Vec<Point3<f64>> = m.vertices.iter().map(|v| origin * v).collect();
    for t in &m.triangles {
        let [a, b, c] = t.map(|i| origin * m.vertices[i as usize]);
        pts.extend(triangle_points(a, b, c));
    }
    pts.into_iter().find(|p| !inside(p))
}

/// An L-shaped prism (0.3 × 0.3 with a 0.2 × 0.2 notch, 0.1 thick) as one object or split in
/// its two convex blocks.
fn l_shape(split: bool) -> Mesh {
    let blocks = [([0.0, 0.0], [0.3, 0.1]), ([0.0, 0.1], [0.1, 0.3])];
    let (mut v, mut t, mut objects) = (Vec::new(), Vec::new(), Vec::new());
    for (k, (lo, hi)) in blocks.iter().enumerate() {
        let base = v.len() as u32;
        for x in [lo[0], hi[0]] {
            for y in [lo[1], hi[1]] {
                for z in [0.0, 0.1] {
                    v.push(Point3::new(x, y, z));
                }
            }
        }
        let start = t.len();
        for f in [
            [0, 1, 3],
            [0, 3, 2],
            [4, 6, 7],
            [4, 7, 5],
            [0, 4, 5],
            [0, 5, 1],
            [2, 3, 7],
            [2, 7, 6],
            [0, 2, 6],
            [0, 6, 4],
            [1, 5, 7],
            [1, 7, 3],
        ] {
            t.push(f.map(|i: u32| i + base));
        }
        if split {
            objects.push((format!("block{k}"), start..t.len()));
        }
    }
    if !split {
        objects.push(("L".to_string(), 0..t.len()));
    }
    Mesh::from_parts("L".into(), v, t, objects).unwrap()
}

#[test]
fn sphere_sets_of_meshes_contain_every_vertex_and_every_triangle() {
    let urdf = data("mesh_robot/urdf/mesh_robot.urdf");
    let model = RobotModel::from_urdf_file(&urdf).unwrap();
    let links = robot_elements(&model, &FileRef::disk(&urdf), "urdf", "").unwrap();
    assert_eq!(links.len(), 4);
    let mut meshes: Vec<(Pose, Mesh)> =
        links.iter().flat_map(|l| l.elements.iter().map(|e| (e.origin, e.geometry.as_mesh().unwrap().clone()))).collect();
    meshes.push((pose_from_xyz_rpy([0.1, 0.2, 0.3], [0.3, -0.2, 0.5]), l_shape(false)));
    meshes.push((Pose::identity(), l_shape(true)));
    for (origin, m) in &meshes {
        let s = spheres::cover(origin, &Geometry::mesh(m.clone().into()));
        assert!(!s.is_empty() && s.len() <= 64 * m.pieces.len(), "{}: {} spheres", m.source, s.len());
        assert_eq!(uncovered(&s, origin, m), None, "{}", m.source);
        // Planted fault: some sphere is needed (without it a point is outside): the check finds it.
        let needed = (0..s.len()).find(|&k| {
            let rest: Vec<Sphere> = s.iter().enumerate().filter(|(i, _)| *i != k).map(|(_, x)| *x).collect();
            uncovered(&rest, origin, m).is_some()
        });
        assert!(needed.is_some(), "{}: the check does not notice a missing sphere", m.source);
    }
    // The L in one object is its hull: the notch is filled in, and the excess says by how much
    // (the middle of the hull's diagonal face, (0.2, 0.2), is 0.1 from the L); split in its two
    // blocks it is exact.
    let (one, two) = (l_shape(false), l_shape(true));
    assert_eq!((one.pieces.len(), two.pieces.len()), (1, 2));
    assert!((one.hull_excess_m() - 0.1).abs() < 1e-6, "{}", one.hull_excess_m());
    assert!(two.hull_excess_m() < 1e-6, "{}", two.hull_excess_m());
    // The world names the filled-in one for a notice, and only that one.
    let f = FileRef::disk(data("mesh_cell.toml"));
    let cell = Cell::load(&f).unwrap();
    let obstacles: Vec<Obstacle> = [("one", one), ("two", two)]
        .into_iter()
        .map(|(name, m)| Obstacle {
            name: name.into(),
            frame: "world".into(),
            pose: pose_from_xyz_rpy([1.0, 0.0, 0.0], [0.0; 3]),
            geometry: Geometry::mesh(m.into()),
        })
        .collect();
    let w = CollisionModel::build(&cell.ensemble, &cell.config, &f, &obstacles, &CollisionConfig::default(), &[]).unwrap();
    let filled = w.filled_in_meshes(1e-3);
    assert_eq!(filled.len(), 1, "{filled:?}");
    assert!(filled[0].0.starts_with("obstacle/one: L, object 'L'") && (filled[0].1 - 0.1).abs() < 1e-6, "{filled:?}");
}

#[test]
fn planner_spheres_covers_mesh_links() {
    let urdf = data("mesh_robot/urdf/mesh_robot.urdf");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_planner"))
        .args(["spheres", "--urdf", urdf.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let model = RobotModel::from_urdf_file(&urdf).unwrap();
    let set = SphereSet::from_toml(&String::from_utf8(out.stdout).unwrap(), &model).unwrap();
    let links: Vec<&str> = set.links.iter().map(|l| l.link.as_str()).collect();
    assert_eq!(links, ["base", "link1", "link2", "tool"]);
    assert_eq!(set, spheres::generate(&model, &FileRef::disk(&urdf)).unwrap());
    // A URDF with a bad mesh: the command fails naming the link and the file.
    let dir = temp("spheres-cli");
    std::fs::write(dir.join("r.urdf"), one_link("<mesh filename=\"meshes/gone.stl\"/>")).unwrap();
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_planner"))
        .args(["spheres", "--urdf", dir.join("r.urdf").to_str().unwrap()])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("link 'l1'") && err.contains("meshes/gone.stl"), "{err}");
}

fn temp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("collision-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(d.join("meshes")).unwrap();
    d
}

fn one_link(geometry: &str) -> String {
    format!(
        r#"<robot name="r"><link name="l0"/><link name="l1"><collision><geometry>{geometry}</geometry></collision></link>
<joint name="j" type="revolute"><parent link="l0"/><child link="l1"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" velocity="1"/></joint></robot>"#
    )
}

#[test]
fn collision_elements_the_world_cannot_represent_are_errors_naming_link_and_file() {
    let dir = temp("bad");
    let w = |name: &str, bytes: &[u8]| std::fs::write(dir.join("meshes").join(name), bytes).unwrap();
    w("empty.stl", b"solid nothing\nendsolid nothing\n");
    w("empty.obj", b"v 0 0 0\nv 1 0 0\nv 0 1 0\n");
    w("short.stl", b"not a mesh");
    w("flat.obj", b"v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nf 1 2 3\nf 2 4 3\n");
    w("broken.dae", b"<COLLADA><library_geometries><geometry id=\"g\"><mesh>");
    w("cube.xyz", b"0 0 0\n");
    // The robot's COLLADA box with its node inside a second transformed node.
    let dae = std::fs::read_to_string(data("mesh_robot/meshes/link2.dae")).unwrap();
    let nested = dae
        .replace("<node id=\"link2\" name=\"link2\">", "<node id=\"outer\"><translate>0 0 1</translate><node id=\"link2\">")
        .replace("</node>", "</node></node>");
    w("nested.dae", nested.as_bytes());
    w("ok.obj", b"v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n");
    let cases: &[(&str, &str, &str)] = &[
        ("<mesh filename=\"meshes/gone.stl\"/>", "meshes/gone.stl", "cannot read"),
        ("<mesh filename=\"meshes/cube.xyz\"/>", "meshes/cube.xyz", "unknown mesh format '.xyz'"),
        ("<mesh filename=\"meshes/empty.stl\"/>", "meshes/empty.stl", "no triangles"),
        ("<mesh filename=\"meshes/empty.obj\"/>", "meshes/empty.obj", "no triangles"),
        ("<mesh filename=\"meshes/short.stl\"/>", "meshes/short.stl", "rejected"),
        ("<mesh filename=\"meshes/broken.dae\"/>", "meshes/broken.dae", "rejected"),
        ("<mesh filename=\"meshes/flat.obj\"/>", "meshes/flat.obj", "flat"),
        ("<mesh filename=\"meshes/nested.dae\"/>", "meshes/nested.dae", "nested node transforms (link2 in outer)"),
        ("<mesh filename=\"meshes/ok.obj\" scale=\"1 0 1\"/>", "meshes/ok.obj", "scale [1.0, 0.0, 1.0]"),
        ("<mesh filename=\"package://nopkg/meshes/ok.obj\"/>", "package://nopkg/meshes/ok.obj", "package 'nopkg' not found"),
        ("<mesh filename=\"http://example.invalid/ok.obj\"/>", "http://example.invalid/ok.obj", "scheme 'http://'"),
        ("<cylinder radius=\"-0.1\" length=\"0.2\"/>", "r.urdf", "cylinder radius -0.1 must be positive"),
    ];
    let file = FileRef::disk(dir.join("r.urdf"));
    for (geometry, named, why) in cases {
        let model = RobotModel::from_urdf_str(&one_link(geometry)).unwrap();
        let e = robot_elements(&model, &file, "members[0].urdf", "arm/").unwrap_err().to_string();
        assert!(e.starts_with("members[0].urdf: link 'arm/l1' <collision> 0: "), "{e}");
        assert!(e.contains(named) && e.contains(why), "{geometry}: {e}");
    }
    // The good one loads (a tetrahedron), so the cases above fail for their own reason.
    let model = RobotModel::from_urdf_str(&one_link("<mesh filename=\"meshes/ok.obj\"/>")).unwrap();
    assert_eq!(robot_elements(&model, &file, "u", "").unwrap()[0].elements.len(), 1);
    // Through a cell: the member's field, the link and the file.
    std::fs::write(dir.join("r.urdf"), one_link("<mesh filename=\"meshes/empty.stl\"/>")).unwrap();
    std::fs::write(dir.join("cell.toml"), "name = \"c\"\ntool = \"arm/l1\"\npart = \"world\"\n[[members]]\nname = \"arm\"\nurdf = \"r.urdf\"\nbase = \"l0\"\ntip = \"l1\"\n").unwrap();
    let cf = FileRef::disk(dir.join("cell.toml"));
    let cell = Cell::load(&cf).unwrap();
    let e = CollisionModel::build(&cell.ensemble, &cell.config, &cf, &[], &CollisionConfig::default(), &[]).unwrap_err();
    assert_eq!(e.field(), "members[0].urdf");
    assert!(e.to_string().contains("link 'arm/l1'") && e.to_string().contains("empty.stl"), "{e}");
    // Obstacles: the field, the obstacle and the file.
    let rock = |file: &str, scale: [f64; 3]| ObstacleConfig {
        name: "rock".into(),
        frame: "world".into(),
        xyz: [0.0; 3],
        rpy: [0.0; 3],
        shape: ObstacleShape::Mesh { file: file.into(), scale },
    };
    for (o, why) in [
        (rock("meshes/none.obj", [1.0; 3]), "cannot read"),
        (rock("meshes/ok.obj", [1.0, 1.0, f64::NAN]), "scale"),
        (rock("meshes/empty.obj", [1.0; 3]), "no triangles"),
    ] {
        let e = Obstacle::from_configs(&[o], &cf).unwrap_err();
        assert_eq!(e.field(), "obstacles[0].shape");
        let s = e.to_string();
        assert!(s.contains("obstacle 'rock'") && s.contains("meshes/") && s.contains(why), "{s}");
    }
}

#[test]
fn mesh_files_resolve_by_package_and_relative_path() {
    let dir = temp("resolve");
    // robots/pkg_a/urdf/a.urdf, robots/pkg_a/meshes, robots/pkg_b/meshes.
    let root = dir.join("robots");
    for d in ["pkg_a/urdf", "pkg_a/meshes", "pkg_b/meshes"] {
        std::fs::create_dir_all(root.join(d)).unwrap();
    }
    let urdf = FileRef::disk(root.join("pkg_a/urdf/a.urdf"));
    let r = |name: &str| resolve_mesh_file(&urdf, name).map(|f| f.path);
    assert_eq!(r("package://pkg_a/meshes/x.stl").unwrap(), root.join("pkg_a/meshes/x.stl"));
    assert_eq!(r("package://pkg_b/meshes/y.stl").unwrap(), root.join("pkg_b/meshes/y.stl"));
    assert_eq!(r("../meshes/x.stl").unwrap(), root.join("pkg_a/urdf/../meshes/x.stl"));
    assert_eq!(r("file:///abs/z.dae").unwrap(), PathBuf::from("/abs/z.dae"));
    assert!(r("package://pkg_c/z.stl").unwrap_err().to_string().contains("package 'pkg_c' not found"));
    assert!(r("https://x/z.stl").unwrap_err().to_string().contains("'https://'"));
    // The nearest named ancestor wins over a sibling of the same name further up.
    std::fs::create_dir_all(root.join("pkg_a/urdf/pkg_a")).unwrap();
    assert_eq!(r("package://pkg_a/m.stl").unwrap(), root.join("pkg_a/m.stl"));
    // Embedded files: configs/scenarios/x.toml finds the embedded folder configs/meshes.
    let emb = FileRef { source: shared::embedded::Source::Embedded, path: "configs/scenarios/x.toml".into() };
    let m = resolve_mesh_file(&emb, "package://meshes/pillar.obj").unwrap();
    assert_eq!(Mesh::load(&m, [1.0; 3]).unwrap().pieces.len(), 1);
}

/// The scenario's world as parry shapes built here: the cell's link primitives from the URDFs,
/// the mesh obstacles as hulls of the vertices read here (OBJ `v`, ASCII STL `vertex`).
struct Reference {
    links: Vec<(shared::kinematics::FrameId, Pose, Box<dyn PShape>)>,
    obstacles: Vec<(String, PPose, Box<dyn PShape>)>,
}

fn reference(sc: &Scenario, file: &Path) -> Reference {
    let e = &sc.cell.ensemble;
    let mut links = Vec::new();
    for m in &sc.cell.config.members {
        let urdf = file.parent().unwrap().join(&sc.config.cell).parent().unwrap().join(&m.urdf);
        for l in RobotModel::from_urdf_file(&urdf).unwrap().links() {
            let Ok(f) = e.frame(&format!("{}/{}", m.name, l.name)) else { continue };
            for c in &l.collisions {
                let v = |x: f64, y: f64, z: f64| Vec3::new(x as f32, y as f32, z as f32);
                let (shape, turn): (Box<dyn PShape>, [f64; 3]) = match c.shape {
                    Shape::Box { size } => (Box::new(Cuboid::new(v(size[0] / 2.0, size[1] / 2.0, size[2] / 2.0))), [0.0; 3]),
                    Shape::Cylinder { radius, length } => {
                        (Box::new(Cylinder::new(length as f32 / 2.0, radius as f32)), [core::f64::consts::FRAC_PI_2, 0.0, 0.0])
                    }
                    ref other => panic!("reference handles boxes and cylinders, not {other:?}"),
                };
                links.push((f, c.origin * pose_from_xyz_rpy([0.0; 3], turn), shape));
            }
        }
    }
    let mut obstacles = Vec::new();
    for o in &sc.config.obstacles {
        assert_eq!(o.frame, "world");
        let pose = pose_from_xyz_rpy(o.xyz, o.rpy);
        let shape: Box<dyn PShape> = match &o.shape {
            ObstacleShape::Mesh { file: mf, scale } => {
                let text = std::fs::read_to_string(file.parent().unwrap().join(mf)).unwrap();
                let pts: Vec<Vec3> = text
                    .lines()
                    .filter_map(|l| l.trim().strip_prefix("v ").or_else(|| l.trim().strip_prefix("vertex ")))
                    .map(|l| {
                        let c: Vec<f64> = l.split_whitespace().map(|x| x.parse().unwrap()).collect();
                        let p = Vector3::new(c[0] * scale[0], c[1] * scale[1], c[2] * scale[2]);
                        Vec3::new(p.x as f32, p.y as f32, p.z as f32)
                    })
                    .collect();
                assert!(pts.len() >= 8, "{mf}: {} vertices read", pts.len());
                Box::new(ConvexPolyhedron::from_convex_hull(&pts).unwrap())
            }
            ObstacleShape::Box { size } => {
                Box::new(Cuboid::new(Vec3::new(size[0] as f32 / 2.0, size[1] as f32 / 2.0, size[2] as f32 / 2.0)))
            }
            other => panic!("reference handles meshes and boxes, not {other:?}"),
        };
        obstacles.push((o.name.clone(), planner::collision::to_parry(&pose), shape));
    }
    Reference { links, obstacles }
}

#[test]
fn a_plan_around_mesh_obstacles_is_clear_by_an_independent_check() {
    let file = repo("configs/scenarios/planar_mobile_arm_mesh.toml");
    let sc = Scenario::load(FileRef::disk(&file)).unwrap_or_else(|e| panic!("{e}"));
    let w = sc.collision.as_ref().unwrap();
    for o in ["obstacle/pillar", "obstacle/crate"] {
        let b = w.bodies.iter().find(|b| b.name == o).unwrap();
        assert!(b.elements[0].geometry.as_mesh().is_some(), "{o}");
    }
    let p = plan(&sc, &mut |_| {}).unwrap_or_else(|e| panic!("{e}")).planned().unwrap_or_else(|e| panic!("{e}"));
    let r = reference(&sc, &file);
    let e = &sc.cell.ensemble;
    let (mut s_scr, mut q) = (e.scratch(), vec![0.0; e.dof()]);
    let mut min = f64::INFINITY;
    let n = 2000;
    for k in 0..=n {
        p.spline.position(k as f64 / n as f64, &mut q);
        e.update(&q, &mut s_scr).unwrap();
        for (f, offset, shape) in &r.links {
            let lp = planner::collision::to_parry(&(e.pose(&s_scr, *f) * offset));
            for (name, op, obs) in &r.obstacles {
                let d = parry3d::query::distance(&lp, shape.as_ref(), op, obs.as_ref()).unwrap().distance as f64;
                assert!(d > 0.0, "s = {}: {} touches obstacle '{name}'", k as f64 / n as f64, e.frame_name(*f));
                min = min.min(d);
            }
        }
    }
    eprintln!("independent clearance to the mesh obstacles: {:.1} mm", min * 1e3);
    // The world had to work: IK put links into the obstacles before collision avoidance.
    assert!(p.report.ik.samples_in_contact[0] > 0, "{:?}", p.report.ik.samples_in_contact);
}

#[test]
fn an_unavoidable_mesh_obstacle_is_named_in_the_failure() {
    // The scenario's obstacles replaced by a mesh rock on the path at s = 0.5, (1.8, 0, 0.15):
    // the end effector must pass through it.
    let file = repo("configs/scenarios/planar_mobile_arm_mesh.toml");
    let text = std::fs::read_to_string(&file).unwrap();
    let text = text[..text.find("[[obstacles]]").unwrap()].to_string()
        + "\n[[obstacles]]\nname = \"rock\"\nxyz = [1.8, 0.0, 0.15]\nshape = { kind = \"mesh\", file = \"../meshes/pillar.obj\", scale = [0.5, 0.5, 0.5] }\n\n[solver]\ntime_limit_s = 5.0\n";
    let sc = Scenario::from_toml(FileRef::disk(&file), &text).unwrap_or_else(|e| panic!("{e}"));
    // Not an error: an outcome, infeasible, naming the pair and where.
    let outcome = plan(&sc, &mut |_| {}).unwrap_or_else(|e| panic!("{e}"));
    let e = match outcome {
        planner::pathcon::PlanOutcome::Infeasible(i) => {
            assert!(
                matches!(&i.constraint, planner::pathcon::Constraint::Collision { pair } if pair.contains("obstacle/rock")),
                "{i:?}"
            );
            i.to_string()
        }
        planner::pathcon::PlanOutcome::TimedOut(t) => t.to_string(),
        planner::pathcon::PlanOutcome::Planned(_) => panic!("planned through the rock on the path"),
    };
    assert!(e.contains("obstacle/rock"), "{e}");
}
