//! The point-to-point suite in `configs/p2p/`: regenerated it is byte-identical to the files
//! checked in; every request loads; every start and goal is collision-free; every witness is
//! a free path from the start to the goal; the confined problems are confined (the straight
//! joint line is blocked); part 4's channel is narrower than the tool.
//!
//! `P2P_SUITE_BLESS=1 cargo test --release -p planner --test p2p_suite` rewrites the files.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use planner::p2p::check::{CollisionCheck, ExactChecker, VALIDATION_STEP, path_free, segment_free};
use planner::p2p::suite::{self, PART4_CHANNEL_WIDTH_M, parts};
use planner::p2p::{Request, SceneCache};

/// Open problems per robot in the checked-in files.
const OPEN_COUNT: usize = 100;

fn suite_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs/p2p")
}

/// Every file under `dir`, relative path → bytes.
fn tree(dir: &Path) -> BTreeMap<String, Vec<u8>> {
    fn walk(root: &Path, d: &Path, out: &mut BTreeMap<String, Vec<u8>>) {
        let Ok(entries) = std::fs::read_dir(d) else { return };
        for e in entries.flatten() {
            let p = e.path();
            if p.is_dir() {
                walk(root, &p, out);
            } else {
                let rel = p.strip_prefix(root).unwrap().to_string_lossy().replace('\\', "/");
                out.insert(rel, std::fs::read(&p).unwrap());
            }
        }
    }
    let mut out = BTreeMap::new();
    walk(dir, dir, &mut out);
    out
}

#[test]
fn regenerated_suite_is_byte_identical_to_the_checked_in_files() {
    let t0 = std::time::Instant::now();
    let tmp = std::env::temp_dir().join(format!("p2p-suite-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&tmp);
    let summary = suite::write_suite(&tmp, OPEN_COUNT).unwrap_or_else(|e| panic!("{e}"));
    eprintln!("generated {} files in {:.2} s", summary.files.len(), t0.elapsed().as_secs_f64());
    for s in &summary.scenarios {
        eprintln!("{:10} straight-line free: {:5}  witness: {:3}  {}", s.name, s.straight_line_free, s.witness_len, s.about);
    }
    for (n, r) in &summary.skipped {
        eprintln!("left out {n}: {r}");
    }
    if std::env::var_os("P2P_SUITE_BLESS").is_some() {
        let dir = suite_dir();
        let _ = std::fs::remove_dir_all(&dir);
        suite::write_suite(&dir, OPEN_COUNT).unwrap_or_else(|e| panic!("{e}"));
    }
    let fresh = tree(&tmp);
    let checked_in = tree(&suite_dir());
    let _ = std::fs::remove_dir_all(&tmp);
    let names = |t: &BTreeMap<String, Vec<u8>>| t.keys().cloned().collect::<Vec<_>>();
    assert_eq!(names(&fresh), names(&checked_in), "the set of files differs from configs/p2p (P2P_SUITE_BLESS=1 rewrites them)");
    for (name, bytes) in &fresh {
        assert!(
            bytes == &checked_in[name],
            "configs/p2p/{name} differs from what the generator writes (P2P_SUITE_BLESS=1 rewrites it)"
        );
    }
    assert_eq!(summary.files, names(&fresh), "the summary lists every written file");
}

/// The confined requests (name → request), from `configs/p2p/confined/`.
fn confined() -> Vec<(String, Request)> {
    let dir = suite_dir().join("confined");
    let mut out: Vec<(String, Request)> = std::fs::read_dir(&dir)
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .filter(|p| {
            let n = p.file_name().unwrap().to_string_lossy().to_string();
            n.ends_with(".json") && !n.ends_with(".witness.json") && !n.ends_with(".subgoal.json")
        })
        .map(|p| {
            let text = std::fs::read_to_string(&p).unwrap();
            let name = p.file_stem().unwrap().to_string_lossy().to_string();
            let req = Request::from_json(&text).unwrap_or_else(|e| panic!("{name}: {e}"));
            (name, req)
        })
        .collect();
    out.sort_by(|a, b| a.0.cmp(&b.0));
    out
}

fn read_configurations(path: &Path) -> Vec<Vec<f64>> {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))).unwrap()
}

const UR5_SCENARIOS: [&str; 17] =
    ["1a", "1b", "2a", "2b", "2c", "3a", "3b", "3c", "3d", "3e", "4a", "4b", "4c", "4d", "4e", "5a", "6a"];

#[test]
fn every_confined_scenario_is_valid_and_its_witness_is_free() {
    let dir = suite_dir().join("confined");
    let all = confined();
    let names: Vec<&str> = all.iter().map(|(n, _)| n.as_str()).collect();
    let mut expected: Vec<String> = UR5_SCENARIOS.iter().map(|s| s.to_string()).collect();
    expected.extend(UR5_SCENARIOS.iter().map(|s| format!("iiwa7-{s}")));
    expected.sort();
    assert_eq!(names, expected, "the UR5 and iiwa7 scenarios");
    let mut cache = SceneCache::default();
    let mut straight_free = Vec::new();
    for (name, req) in &all {
        assert_eq!(req.time_limit_s, 5.0);
        assert_eq!(req.seed, 0);
        assert_eq!(req.planner, planner::p2p::PlannerName::Auto);
        let scene = cache.scene(req, &dir).unwrap_or_else(|e| panic!("{name}: {e}"));
        // The part's mesh is read as one convex piece per slab of the generator.
        let part = req.scene.iter().find(|o| o.name.starts_with("part")).unwrap();
        let k: usize = part.name["part".len()..].parse().unwrap();
        let body = scene.obstacles.iter().find(|b| b.name == part.name).unwrap();
        assert_eq!(body.shapes.len(), parts()[k - 1].slabs.len(), "{name}: pieces of {}", part.name);
        let mut checker = ExactChecker::new(&scene);
        assert_eq!(checker.first_touch(&req.start), None, "{name}: start");
        assert_eq!(checker.first_touch(&req.goal), None, "{name}: goal");
        assert!(scene.outside_limits(&req.start).is_none() && scene.outside_limits(&req.goal).is_none(), "{name}: limits");
        let witness = read_configurations(&dir.join(format!("{name}.witness.json")));
        assert!(witness.len() >= 2, "{name}: witness of {} points", witness.len());
        assert_eq!(witness[0], req.start, "{name}: the witness starts at the start");
        let end = witness.last().unwrap();
        let d = end.iter().zip(&req.goal).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
        assert!(d <= req.goal_tolerance, "{name}: the witness ends {d} rad from the goal");
        assert_eq!(path_free(&mut checker, &witness, VALIDATION_STEP), None, "{name}: witness blocked");
        for q in &witness {
            assert!(scene.outside_limits(q).is_none(), "{name}: witness outside the limits");
        }
        let mut scratch = Vec::new();
        if segment_free(&mut checker, &req.start, &req.goal, VALIDATION_STEP, &mut scratch) {
            straight_free.push(name.clone());
        }
    }
    eprintln!("straight line free: {straight_free:?} of {}", all.len());
    assert_eq!(straight_free, EXPECTED_STRAIGHT_FREE, "the scenarios whose straight joint line start → goal is free");
}

/// Scenarios whose start → goal straight joint line is free (the rest are confined).
/// 2b turns the foot under the lid, inside a box with room to turn; 4a goes straight down
/// through a wide opening (the chapter's easiest cases: 11 and 3 expansions in Table 3.1).
const EXPECTED_STRAIGHT_FREE: [&str; 4] = ["2b", "4a", "iiwa7-2b", "iiwa7-4a"];

/// A planted fault: the witness of 3c with its middle waypoints removed (start → goal
/// straight) is refused, and a witness checked against the wrong part is refused.
#[test]
fn a_broken_witness_is_refused() {
    let dir = suite_dir().join("confined");
    let all = confined();
    let (_, req) = all.iter().find(|(n, _)| n == "3c").unwrap();
    let scene = SceneCache::default().scene(req, &dir).unwrap();
    let mut checker = ExactChecker::new(&scene);
    let w = read_configurations(&dir.join("3c.witness.json"));
    let cut = vec![w[0].clone(), w.last().unwrap().clone()];
    assert!(path_free(&mut checker, &cut, VALIDATION_STEP).is_some());
    // 4b's witness moves over part 4; against part 1's scene (walls where part 4 has holes)
    // it hits the part.
    let (_, r4) = all.iter().find(|(n, _)| n == "4b").unwrap();
    let w4 = read_configurations(&dir.join("4b.witness.json"));
    let mut wrong = r4.clone();
    wrong.scene = all.iter().find(|(n, _)| n == "2a").unwrap().1.scene.clone();
    let s2 = SceneCache::default().scene(&wrong, &dir).unwrap();
    assert!(path_free(&mut ExactChecker::new(&s2), &w4, VALIDATION_STEP).is_some());
}

/// 4e: start and goal face each other across part 4's slit, which is narrower than the
/// tool's smallest cross-section, so no path runs through it; the shipped subgoal is a
/// witness waypoint above the part, collision-free.
#[test]
fn scenario_4e_channel_is_too_narrow_and_its_subgoal_is_on_the_witness() {
    assert!(PART4_CHANNEL_WIDTH_M < suite::tool_min_cross_section_m());
    // The slit is the only gap in partition AB: the partition's pieces cover its full span
    // but for a band of exactly the channel width.
    let p4 = &parts()[3];
    let ab: Vec<_> = p4.slabs.iter().filter(|s| s.name.starts_with("partition_ab")).collect();
    let covered: f64 = ab.iter().filter(|s| s.max[2] - s.min[2] > 0.1).map(|s| s.max[0] - s.min[0]).sum();
    assert!((0.20 - covered - PART4_CHANNEL_WIDTH_M).abs() < 1e-9, "covered {covered}");
    let dir = suite_dir().join("confined");
    for name in ["4e", "iiwa7-4e"] {
        let Some((_, req)) = confined().into_iter().find(|(n, _)| n == name) else {
            assert_eq!(name, "iiwa7-4e", "4e must exist");
            continue;
        };
        let sub: Vec<f64> =
            serde_json::from_str(&std::fs::read_to_string(dir.join(format!("{name}.subgoal.json"))).unwrap()).unwrap();
        let w = read_configurations(&dir.join(format!("{name}.witness.json")));
        assert!(w.contains(&sub), "{name}: the subgoal is a witness waypoint");
        let scene = SceneCache::default().scene(&req, &dir).unwrap();
        let mut c = ExactChecker::new(&scene);
        assert_eq!(c.first_touch(&sub), None);
        // The subgoal holds the tool above the part: its foot is higher than the part's top.
        let tip = scene.chain.tip_pose(&sub).unwrap();
        assert!(
            tip.translation.z - suite::TOOL_SHANK_M > 0.14,
            "{name}: subgoal foot at {}",
            tip.translation.z - suite::TOOL_SHANK_M
        );
    }
}

/// Open problems (of [`OPEN_COUNT`]) whose straight joint line start → goal is free: start
/// and goal sit in different cells, gaps or sides, but a line in joint space often clears a
/// shelf board or a cage rail anyway.
const OPEN_STRAIGHT_FREE: [(&str, usize); 3] = [("ur5", 34), ("iiwa7", 33), ("iiwa7-gripper", 40)];

#[test]
fn open_problems_are_valid() {
    let dir = suite_dir().join("open");
    let mut cache = SceneCache::default();
    for robot in suite::OpenRobot::ALL {
        let text = std::fs::read_to_string(dir.join(format!("{}.jsonl", robot.as_str()))).unwrap();
        let reqs: Vec<Request> = text.lines().map(|l| Request::from_json(l).unwrap_or_else(|e| panic!("{e}"))).collect();
        assert_eq!(reqs.len(), OPEN_COUNT, "{}", robot.as_str());
        let mut kinds = std::collections::BTreeMap::new();
        let mut straight_free = 0;
        for (i, r) in reqs.iter().enumerate() {
            let scene = cache.scene(r, &dir).unwrap_or_else(|e| panic!("{} #{i}: {e}", robot.as_str()));
            let mut c = ExactChecker::new(&scene);
            assert_eq!(c.first_touch(&r.start), None, "{} #{i} start", robot.as_str());
            assert_eq!(c.first_touch(&r.goal), None, "{} #{i} goal", robot.as_str());
            assert!(scene.outside_limits(&r.start).is_none() && scene.outside_limits(&r.goal).is_none());
            let arm = if robot == suite::OpenRobot::Ur5 { suite::Arm::Ur5 } else { suite::Arm::Iiwa7 };
            assert!(!arm.separated(&r.start, &r.goal), "{} #{i}: the goal is past a blocked joint value", robot.as_str());
            let kind = r.scene[1].name.split('_').next().unwrap().to_string();
            assert!(
                r.scene[1..].iter().all(|o| o.name.starts_with(&format!("{kind}_"))),
                "{} #{i}: one kind per scene",
                robot.as_str()
            );
            *kinds.entry(kind).or_insert(0) += 1;
            let mut scratch = Vec::new();
            straight_free += usize::from(segment_free(&mut c, &r.start, &r.goal, VALIDATION_STEP, &mut scratch));
        }
        eprintln!("{}: {kinds:?}, straight line free in {straight_free}", robot.as_str());
        let expected: BTreeMap<String, usize> =
            ["bin", "cage", "shelf", "table"].iter().map(|k| (k.to_string(), OPEN_COUNT / 4)).collect();
        assert_eq!(kinds, expected, "{}: shelves, tables, bins and cages", robot.as_str());
        let want = OPEN_STRAIGHT_FREE.iter().find(|(n, _)| *n == robot.as_str()).unwrap().1;
        assert_eq!(straight_free, want, "{}: problems whose straight joint line is free", robot.as_str());
    }
    // The generator is deterministic and answers a different seed with different problems.
    let a = suite::open_problems(suite::OpenRobot::Ur5, 3, 0, &suite_dir()).unwrap();
    let b = suite::open_problems(suite::OpenRobot::Ur5, 3, 0, &suite_dir()).unwrap();
    let c = suite::open_problems(suite::OpenRobot::Ur5, 3, 1, &suite_dir()).unwrap();
    assert_eq!(a, b);
    assert_ne!(a, c);
}

/// The UR5 SRDF disables one pair, base_link–upper_arm_link: with every other pair disabled,
/// that pair alone touches in every sampled configuration (so disabling it hides nothing),
/// while with the suite's SRDF most sampled configurations are free (the other pairs live).
#[test]
fn ur5_srdf_disables_only_a_pair_that_touches_in_every_configuration() {
    use rand::{RngExt, SeedableRng};
    let links =
        ["base_link", "shoulder_link", "upper_arm_link", "forearm_link", "wrist_1_link", "wrist_2_link", "wrist_3_link", "tool0"];
    let mut others = String::new();
    for (i, a) in links.iter().enumerate() {
        for b in &links[i + 1..] {
            if (*a, *b) != ("base_link", "upper_arm_link") {
                others += &format!("<disable_collisions link1=\"{a}\" link2=\"{b}\"/>\n");
            }
        }
    }
    let tmp = std::env::temp_dir().join(format!("p2p-suite-srdf-{}.srdf", std::process::id()));
    std::fs::write(&tmp, format!("<robot name=\"ur5\">\n{others}</robot>\n")).unwrap();
    let dir = suite_dir().join("confined");
    let mut req = confined().into_iter().find(|(n, _)| n == "1a").unwrap().1;
    req.scene.clear();
    req.attached.clear();
    let with_suite_srdf = SceneCache::default().scene(&req, &dir).unwrap();
    req.robot.srdf = Some(tmp.display().to_string());
    let only_pair = SceneCache::default().scene(&req, &dir).unwrap();
    let _ = std::fs::remove_file(&tmp);
    assert_eq!(only_pair.self_pairs.len(), 1);
    let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(7);
    let (mut c1, mut c2) = (ExactChecker::new(&only_pair), ExactChecker::new(&with_suite_srdf));
    let mut free = 0;
    for _ in 0..500 {
        let q: Vec<f64> = only_pair.limits.iter().map(|l| rng.random_range(l.lower.max(-3.2)..l.upper.min(3.2))).collect();
        assert!(c1.first_touch(&q).is_some(), "base_link and upper_arm_link apart at {q:?}");
        free += usize::from(c2.first_touch(&q).is_none());
    }
    assert!(free > 250, "{free} of 500 sampled configurations free with the suite's SRDF");
}

/// Every UR5 configuration with a joint at one of its blocked values touches the floor or
/// the arm itself (2000 samples each, the other joints uniform within their limits), and
/// half a radian away from it most do not: the values split the joint space, and the open
/// problems rightly never ask to cross them.
#[test]
fn ur5_blocked_joint_values_touch_in_every_sampled_configuration() {
    use core::f64::consts::FRAC_PI_2;
    use rand::{RngExt, SeedableRng};
    let dir = suite_dir().join("open");
    let text = std::fs::read_to_string(dir.join("ur5.jsonl")).unwrap();
    let mut req = Request::from_json(text.lines().next().unwrap()).unwrap();
    req.scene.retain(|o| o.name == "floor");
    assert_eq!(req.scene.len(), 1, "the open scenes have a floor");
    let scene = SceneCache::default().scene(&req, &dir).unwrap();
    let mut c = ExactChecker::new(&scene);
    let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(11);
    let blocked = suite::Arm::Ur5.blocked_joint_values();
    assert!(!blocked.is_empty());
    for &(j, v) in blocked {
        let mut free_nearby = 0;
        for _ in 0..2000 {
            let mut q: Vec<f64> = scene.limits.iter().map(|l| rng.random_range(l.lower..l.upper)).collect();
            q[j] = v;
            assert!(c.collides(&q), "joint {j} at {v}: free at {q:?}");
            q[j] = v + if v > 0.0 { -FRAC_PI_2 } else { FRAC_PI_2 };
            free_nearby += usize::from(!c.collides(&q));
        }
        assert!(free_nearby > 200, "joint {j} at {v}: only {free_nearby} of 2000 free a quarter turn away");
    }
}

/// The FMM occupancy decided by face-plane bounds (parry3d only near surfaces) is the
/// occupancy parry3d gives at every cell, on every part of the suite, over a grid around the
/// part (cell size as the grid's volume gives it) and the same grid shifted by 3.7 mm.
#[test]
fn occupancy_by_bounds_matches_parry_at_every_cell() {
    use planner::p2p::search::fmm::Occupancy;
    let dir = suite_dir().join("confined");
    for (name, req) in confined().into_iter().filter(|(n, _)| ["1a", "2a", "3a", "4a", "5a", "6a"].contains(&n.as_str())) {
        let scene = SceneCache::default().scene(&req, &dir).unwrap();
        let (mut lo, mut hi) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
        for o in &scene.obstacles {
            for (p, _) in &o.shapes {
                for k in 0..3 {
                    lo[k] = lo[k].min(p.translation.vector[k] - 0.3);
                    hi[k] = hi[k].max(p.translation.vector[k] + 0.3);
                }
            }
        }
        for shift in [0.0, 0.0037] {
            let lo = lo.map(|v| v + shift);
            let t0 = std::time::Instant::now();
            let fast = Occupancy::new(&scene, lo, hi);
            let t1 = std::time::Instant::now();
            let exact = Occupancy::new_exact(&scene, lo, hi);
            eprintln!("{name}: {} cells, by bounds {:?}, by parry3d {:?}", exact.blocked.len(), t1 - t0, t1.elapsed());
            assert_eq!((fast.h, fast.dims), (exact.h, exact.dims));
            let differ = fast.blocked.iter().zip(&exact.blocked).filter(|(a, b)| a != b).count();
            let blocked = exact.blocked.iter().filter(|b| **b).count();
            assert_eq!(differ, 0, "{name}: {differ} of {} cells differ", exact.blocked.len());
            assert!(blocked > 100, "{name}: the part blocks {blocked} cells");
        }
    }
}

/// The untidy march (the default) against Sethian's heap on the distance fields CODES3 builds
/// for the UR5 scenarios of every part: the same cells reached, T within a fraction of a cell
/// everywhere, and the times of both (printed; the bench measures them in the planning times).
#[test]
fn untidy_march_stays_within_a_cell_of_the_heap_march() {
    use planner::p2p::search::codes3;
    use planner::p2p::search::fmm::{DistanceField, March, Occupancy};
    use std::sync::Arc;
    let dir = suite_dir().join("confined");
    for (name, req) in confined().into_iter().filter(|(n, _)| ["1a", "2a", "3a", "4a", "5a", "6a"].contains(&n.as_str())) {
        let scene = SceneCache::default().scene(&req, &dir).unwrap();
        let point = codes3::tool_point(&scene);
        let (xs, xg) = (codes3::tool_pose(&scene, &point, &req.start).0, codes3::tool_pose(&scene, &point, &req.goal).0);
        let lo = [0, 1, 2].map(|k| xs[k].min(xg[k]) - 0.25);
        let hi = [0, 1, 2].map(|k| xs[k].max(xg[k]) + 0.25);
        let occ = Arc::new(Occupancy::new(&scene, lo, hi));
        let t0 = std::time::Instant::now();
        let heap = DistanceField::march(occ.clone(), &xg, Some(&xs), March::Heap);
        let t1 = std::time::Instant::now();
        let untidy = DistanceField::march(occ.clone(), &xg, Some(&xs), March::Untidy);
        let t2 = std::time::Instant::now();
        let mut worst: f64 = 0.0;
        let mut reached = 0;
        for (a, b) in heap.t.iter().zip(&untidy.t) {
            if a.is_finite() && b.is_finite() {
                worst = worst.max((a - b).abs());
                reached += 1;
            }
        }
        let (na, nb) = (heap.t.iter().filter(|v| v.is_finite()).count(), untidy.t.iter().filter(|v| v.is_finite()).count());
        eprintln!(
            "{name}: {reached} cells, heap {:?}, untidy {:?}, |ΔT| ≤ {:.2} mm (h {:.1} mm)",
            t1 - t0,
            t2 - t1,
            worst * 1e3,
            occ.h * 1e3
        );
        assert!(na.abs_diff(nb) * 100 < na, "{name}: {na} cells reached by the heap, {nb} untidy");
        assert!(worst < 0.5 * occ.h, "{name}: T differs by {worst} m, h = {} m", occ.h);
        assert!(reached > 10_000, "{name}: {reached} cells");
    }
}
