//! What a mesh costs the collision world (planner::collision): one exact query between a
//! link-like cylinder (r 0.05 m, 0.4 m) and a box (0.2 × 0.15 × 0.1 m) as parry3d primitives,
//! as convex hulls of their tessellations (what the world uses for meshes) and as triangle
//! meshes of the same tessellations, at 64 poses from 5 mm of penetration to 25 mm apart,
//! cycled. `distance` is the final check's query, `contact` with a 5 mm prediction the
//! optimiser's. Then the world level: `CollisionModel::contacts` over the mesh-only test robot
//! against the same robot in primitives (planner/tests/data), and the one-off cost of making
//! a mesh's convex piece against parry's convex decomposition (VHACD) of the same mesh.
//! Run: `cargo bench -p planner --bench collision_distance`.
#![allow(missing_docs)]

use std::hint::black_box;
use std::path::Path;

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::Point3;
use parry3d::math::{Pose as PPose, Rot3, Vec3};
use parry3d::shape::{ConvexPolyhedron, Cuboid, Cylinder, SharedShape, TriMesh};
use planner::collision::{CollisionConfig, CollisionModel, Mesh, Obstacle, Placement};
use shared::config::Cell;
use shared::embedded::FileRef;

/// An n-gon prism inscribed in the cylinder (axis y, as parry's), and its triangles.
fn prism(r: f32, half: f32, n: usize) -> (Vec<Vec3>, Vec<[u32; 3]>) {
    let mut v: Vec<Vec3> = (0..2 * n)
        .map(|k| {
            let a = core::f32::consts::TAU * (k % n) as f32 / n as f32;
            Vec3::new(r * a.cos(), if k < n { -half } else { half }, r * a.sin())
        })
        .collect();
    v.push(Vec3::new(0.0, -half, 0.0));
    v.push(Vec3::new(0.0, half, 0.0));
    let (b, t) = (2 * n as u32, 2 * n as u32 + 1);
    let mut f = Vec::new();
    for k in 0..n as u32 {
        let k1 = (k + 1) % n as u32;
        f.extend([[k, n as u32 + k1, k1], [k, n as u32 + k, n as u32 + k1], [b, k1, k], [t, n as u32 + k, n as u32 + k1]]);
    }
    (v, f)
}

fn cuboid_mesh(h: Vec3) -> (Vec<Vec3>, Vec<[u32; 3]>) {
    let v = (0..8)
        .map(|i| {
            Vec3::new(
                if i & 4 != 0 { h.x } else { -h.x },
                if i & 2 != 0 { h.y } else { -h.y },
                if i & 1 != 0 { h.z } else { -h.z },
            )
        })
        .collect();
    let f = vec![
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
    ];
    (v, f)
}

/// 64 poses of the cylinder relative to the box: random orientations, moved along a random
/// direction until the primitives' signed distance is the target (−5 … 25 mm).
fn poses(cyl: &Cylinder, cub: &Cuboid) -> Vec<(PPose, PPose)> {
    let mut x: u64 = 0x9e37_79b9_7f4a_7c15;
    let mut rnd = || {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        (x >> 11) as f32 / (1u64 << 53) as f32
    };
    let box_pose = PPose::IDENTITY;
    (0..64)
        .map(|k| {
            let target = -0.005 + 0.030 * k as f32 / 63.0;
            let rot = Rot3::from_scaled_axis(Vec3::new(rnd() - 0.5, rnd() - 0.5, rnd() - 0.5) * 6.0);
            let dir = Vec3::new(rnd() - 0.5, rnd() - 0.5, rnd() - 0.5).normalize();
            let d = |s: f32| {
                let p = PPose::from_parts(dir * s, rot);
                parry3d::query::contact(&p, cyl, &box_pose, cub, 1.0).unwrap().map_or(1.0, |c| c.dist)
            };
            let (mut lo, mut hi) = (0.0f32, 1.0f32);
            for _ in 0..40 {
                let mid = 0.5 * (lo + hi);
                if d(mid) < target { lo = mid } else { hi = mid }
            }
            (PPose::from_parts(dir * hi, rot), box_pose)
        })
        .collect()
}

fn queries(c: &mut Criterion) {
    let cyl = Cylinder::new(0.2, 0.05);
    let h = Vec3::new(0.1, 0.075, 0.05);
    let cub = Cuboid::new(h);
    let ps = poses(&cyl, &cub);
    let (bv, bf) = cuboid_mesh(h);
    let box_hull = SharedShape::new(ConvexPolyhedron::from_convex_hull(&bv).unwrap());
    let box_tri = SharedShape::new(TriMesh::new(bv, bf).unwrap());
    let mut shapes: Vec<(String, SharedShape, SharedShape)> =
        vec![("primitives".into(), SharedShape::new(cyl), SharedShape::new(cub))];
    for n in [32, 512] {
        let (v, f) = prism(0.05, 0.2, n);
        shapes.push((
            format!("hull_{n}gon"),
            SharedShape::new(ConvexPolyhedron::from_convex_hull(&v).unwrap()),
            box_hull.clone(),
        ));
        shapes.push((format!("trimesh_{n}gon"), SharedShape::new(TriMesh::new(v, f).unwrap()), box_tri.clone()));
    }
    let mut g = c.benchmark_group("pair_distance");
    for (name, a, b) in &shapes {
        let mut k = 0;
        g.bench_function(name.as_str(), |bch| {
            bch.iter(|| {
                let (pa, pb) = &ps[k % ps.len()];
                k += 1;
                black_box(parry3d::query::distance(pa, a.as_ref(), pb, b.as_ref()).unwrap())
            })
        });
    }
    g.finish();
    let mut g = c.benchmark_group("pair_contact_5mm");
    for (name, a, b) in &shapes {
        let mut k = 0;
        g.bench_function(name.as_str(), |bch| {
            bch.iter(|| {
                let (pa, pb) = &ps[k % ps.len()];
                k += 1;
                black_box(parry3d::query::contact(pa, a.as_ref(), pb, b.as_ref(), 0.005).unwrap())
            })
        });
    }
    g.finish();
}

fn world(c: &mut Criterion) {
    let data = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data");
    let mut g = c.benchmark_group("world_contacts");
    for cell in ["primitive_cell.toml", "mesh_cell.toml"] {
        let f = FileRef::disk(data.join(cell));
        let cell_ = Cell::load(&f).unwrap();
        let obs = Obstacle::from_configs(&[], &f).unwrap();
        let w = CollisionModel::build(&cell_.ensemble, &cell_.config, &f, &obs, &CollisionConfig::default(), &[]).unwrap();
        let e = &cell_.ensemble;
        let mut x: u64 = 7;
        let placements: Vec<Placement> = (0..64)
            .map(|_| {
                let q: Vec<f64> = (0..3)
                    .map(|_| {
                        x ^= x << 13;
                        x ^= x >> 7;
                        x ^= x << 17;
                        ((x >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 5.0
                    })
                    .collect();
                let mut s = e.scratch();
                e.update(&q, &mut s).unwrap();
                let mut pl = Placement::default();
                w.place(e, &s, &mut pl);
                pl
            })
            .collect();
        let mut out = Vec::new();
        let mut k = 0;
        g.bench_function(cell.trim_end_matches("_cell.toml"), |b| {
            b.iter(|| {
                k += 1;
                black_box(w.contacts(&placements[k % 64], w.margin_m, &mut out))
            })
        });
    }
    g.finish();
}

fn build(c: &mut Criterion) {
    let mut g = c.benchmark_group("piece_build");
    g.sample_size(10);
    for n in [32, 512] {
        let (v, f) = prism(0.05, 0.2, n);
        let pts: Vec<Point3<f64>> = v.iter().map(|p| Point3::new(p.x as f64, p.y as f64, p.z as f64)).collect();
        let nt = f.len();
        g.bench_function(format!("hull_{n}gon"), |b| {
            b.iter(|| black_box(Mesh::from_parts("p".into(), pts.clone(), f.clone(), vec![("p".into(), 0..nt)]).unwrap()))
        });
        g.bench_function(format!("vhacd_{n}gon"), |b| b.iter(|| black_box(SharedShape::convex_decomposition(&v, &f))));
    }
    g.finish();
}

criterion_group!(benches, queries, world, build);
criterion_main!(benches);
