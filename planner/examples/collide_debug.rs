//! Prints, for a scenario planned without collision avoidance, the closest body pairs at a
//! few s (exact parry3d distances, bounding-sphere lower bounds). For tuning collision
//! geometry, allowed pairs and obstacles:
//! `cargo run --release -p planner --example collide_debug -- FILE`.

use planner::pathcon::{plan, scenario::Scenario};
use shared::embedded::FileRef;
use shared::spline::BSpline;

fn main() {
    let file = std::env::args().nth(1).expect("scenario file");
    let mut sc = Scenario::load(FileRef::disk(&file)).unwrap_or_else(|e| panic!("{e}"));
    let Some(model) = sc.collision.take() else {
        println!("no collision pairs to check");
        return;
    };
    let p = plan(&sc, &mut |_| {}).unwrap_or_else(|e| panic!("{e}")).planned().unwrap_or_else(|e| panic!("{e}"));
    let e = &sc.cell.ensemble;
    println!("{} bodies, {} pairs", model.bodies.len(), model.pairs.len());
    let mut q = vec![0.0; e.dof()];
    for s in [0.0, 0.25, 0.5, 0.75, 1.0] {
        p.spline.position(s, &mut q);
        let still = BSpline::new(1, e.dof(), vec![0.0, 0.0, 1.0, 1.0], [q.clone(), q.clone()].concat()).unwrap();
        let mut rows = Vec::new();
        for &(a, b) in &model.pairs {
            let one = planner::collision::CollisionModel { pairs: vec![(a, b)], ..model.clone() };
            let d = one.check(e, &still, 1).0.min_m;
            if d < 0.05 {
                rows.push((d, format!("{} – {}", model.bodies[a].name, model.bodies[b].name)));
            }
        }
        rows.sort_by(|x, y| x.0.partial_cmp(&y.0).unwrap());
        println!("s = {s}:");
        for (d, n) in rows.iter().take(8) {
            println!("  {:7.1} mm   {n}", d * 1e3);
        }
    }
}
