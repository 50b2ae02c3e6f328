//! The cell's free moves (`job::FreeMoves`): a move whose straight joint-space line is free
//! stays that line; one that a post blocks goes around it — every configuration of the
//! returned path and of its timed trajectory free by the cell's exact world checker at
//! ≤ 0.5° per joint, the trajectory within half the speed limits (finite differences); a
//! spline that passes through the post is refused naming the post.

use planner::collision::{CollisionConfig, CollisionModel, Geometry, Obstacle};
use planner::job::{FreeMoves, MoveError, spline_move};
use planner::p2p::{CollisionCheck, WorldChecker};
use shared::config::Cell;
use shared::embedded::FileRef;
use shared::kinematics::Shape;
use shared::math::pose_from_xyz_rpy;

fn world(with_post: bool) -> (Cell, CollisionModel) {
    let file = FileRef::disk(concat!(env!("CARGO_MANIFEST_DIR"), "/../configs/cells/iiwa_single.toml"));
    let cell = Cell::load(&file).unwrap();
    let post = Obstacle {
        name: "post".into(),
        frame: "world".into(),
        pose: pose_from_xyz_rpy([0.45, 0.0, 0.55], [0.0; 3]),
        geometry: Geometry::primitive(Shape::Box { size: [0.06, 0.06, 0.12] }).unwrap(),
    };
    let obstacles = if with_post { vec![post] } else { vec![] };
    let frames = [(cell.tool, cell.part)];
    let m = CollisionModel::build(&cell.ensemble, &cell.config, &file, &obstacles, &CollisionConfig::default(), &frames).unwrap();
    (cell, m)
}

const A: [f64; 7] = [1.2, 0.7, 0.0, -1.2, 0.0, 0.9, 0.0];
const B: [f64; 7] = [-1.2, 0.7, 0.0, -1.2, 0.0, 0.9, 0.0];

fn free_at(c: &mut WorldChecker<'_>, a: &[f64], b: &[f64]) -> bool {
    let n = 2000;
    (0..=n).all(|k| {
        let t = k as f64 / n as f64;
        let q: Vec<f64> = a.iter().zip(b).map(|(x, y)| x + t * (y - x)).collect();
        !c.collides(&q)
    })
}

#[test]
fn a_free_straight_move_stays_straight() {
    let (cell, m) = world(false);
    let free = FreeMoves::new(&cell.ensemble, Some(m));
    let path = free.path(&A, &B, "test").unwrap();
    assert_eq!(path, vec![A.to_vec(), B.to_vec()]);
}

#[test]
fn a_blocked_move_goes_around_the_post() {
    let (cell, m) = world(true);
    let mut c = WorldChecker::new(&cell.ensemble, &m);
    assert!(!c.collides(&A) && !c.collides(&B));
    assert!(!free_at(&mut c, &A, &B), "the post must block the straight sweep");
    let free = FreeMoves::new(&cell.ensemble, Some(m.clone()));
    let path = free.path(&A, &B, "test").unwrap();
    assert!(path.len() >= 3, "{path:?}");
    assert_eq!(path.first().unwrap(), &A.to_vec());
    assert_eq!(path.last().unwrap(), &B.to_vec());
    for w in path.windows(2) {
        assert!(free_at(&mut c, &w[0], &w[1]));
    }
    let mv = free.joint_move(&A, &B, 0.5, "test").unwrap();
    let (n, t) = (5000, mv.duration_s());
    let limits = cell.ensemble.limits();
    let mut prev = mv.q_at(0.0);
    for k in 1..=n {
        let q = mv.q_at(k as f64 / n as f64);
        assert!(!c.collides(&q), "the timed move touches at s = {}", k as f64 / n as f64);
        for (j, (x, y)) in q.iter().zip(&prev).enumerate() {
            let v = (x - y).abs() / (t / n as f64);
            assert!(v <= 0.5 * limits[j].velocity * 1.001, "joint {j} at {v} rad/s");
        }
        prev = q;
    }
    for (x, y) in mv.end_q().iter().zip(&B) {
        assert!((x - y).abs() < 1e-9);
    }
}

#[test]
fn a_spline_through_the_post_is_refused_naming_it() {
    let (cell, m) = world(true);
    let free = FreeMoves::new(&cell.ensemble, Some(m));
    let e = &cell.ensemble;
    let sweep = spline_move(&[&A, &A, &B, &B], 4.0, e.limits(), e.joint_names()).unwrap();
    match free.check(&sweep, "the sweep") {
        Err(MoveError::Blocked(why)) => assert!(why.contains("obstacle/post"), "{why}"),
        other => panic!("{other:?}"),
    }
}
