//! The six hollow test parts of §3.4 (Fig. 3.2), generated as unions of axis-aligned slabs.
//!
//! **Why slabs.** The collision world replaces each object of a mesh file by its convex hull
//! (`collision::mesh`), so a hollow part is written as one OBJ object per convex piece: a
//! floor, walls, partitions and lids, each a box, with openings left as gaps between boxes.
//! A plate with rectangular holes is cut on the grid of its hole edges and the cells that are
//! not holes are merged along rows, so every piece is a box and every hole really is open.
//!
//! **Frame.** Part frame: origin at the centre of the part's underside, z up, metres. The
//! scenarios place a part on the table in front of the robot.
//!
//! **Sizes.** Chosen for the L tool of [`super::l_tool`] (0.025 m square bars, a 0.15 m
//! shank, a 0.08 m foot): the narrow openings (lid slots, part 6's side window) are wider
//! than the tool's footprint in its passing orientation by 1.5–1.75 cm each side, the large
//! holes of parts 3 and 4 by 3 cm; the partition windows leave the foot 1.5–2 cm above and
//! below. Part 4's channel is narrower than the tool's smallest cross-section, so no tool
//! pose fits through it. Interiors are 0.10–0.14 m high: the shank is 0.15 m and the wrist
//! (radius 0.045 m) must stay above the lid.
//!
//! Owns: the part geometry and its OBJ text. Must not touch: scenarios, robots.

use std::fmt::Write as _;

/// One convex piece: an axis-aligned box, part frame (m).
#[derive(Debug, Clone, PartialEq)]
pub struct Slab {
    /// Object name in the OBJ file.
    pub name: String,
    /// Lower corner (m).
    pub min: [f64; 3],
    /// Upper corner (m).
    pub max: [f64; 3],
}

/// A hollow part: its name (file stem) and pieces.
#[derive(Debug, Clone, PartialEq)]
pub struct Part {
    /// File stem (`part1` … `part6`).
    pub name: String,
    /// What it is for (§3.4).
    pub about: &'static str,
    /// Convex pieces.
    pub slabs: Vec<Slab>,
}

/// Floor and wall thickness of every part (m).
pub const WALL_M: f64 = 0.01;

/// Part 4's channel between regions A and B: a vertical slit this wide (m), narrower than
/// the tool's smallest cross-section, so scenario 4e must leave the part and re-enter.
pub const PART4_CHANNEL_WIDTH_M: f64 = 0.015;

/// A rectangle in the plate's own (u, v) coordinates: [u0, u1, v0, v1].
type Rect = [f64; 4];

/// Which world axis a plate's normal runs along.
#[derive(Debug, Clone, Copy)]
enum Normal {
    X,
    Y,
    Z,
}

/// The boxes of a plate: thickness `[n0, n1]` along `normal`, extent `outer` in (u, v) (for
/// Z: (x, y); for Y: (x, z); for X: (y, z)), minus `holes`.
fn plate(name: &str, normal: Normal, n: [f64; 2], outer: Rect, holes: &[Rect]) -> Vec<Slab> {
    let mut us = vec![outer[0], outer[1]];
    let mut vs = vec![outer[2], outer[3]];
    for h in holes {
        us.extend([h[0].clamp(outer[0], outer[1]), h[1].clamp(outer[0], outer[1])]);
        vs.extend([h[2].clamp(outer[2], outer[3]), h[3].clamp(outer[2], outer[3])]);
    }
    let sort = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v.dedup_by(|a, b| (*a - *b).abs() < 1e-12);
    };
    sort(&mut us);
    sort(&mut vs);
    let in_hole = |u: f64, v: f64| holes.iter().any(|h| u > h[0] && u < h[1] && v > h[2] && v < h[3]);
    let mut rects: Vec<Rect> = Vec::new();
    for vw in vs.windows(2) {
        let vm = 0.5 * (vw[0] + vw[1]);
        let mut run: Option<[f64; 2]> = None;
        for uw in us.windows(2) {
            let um = 0.5 * (uw[0] + uw[1]);
            if in_hole(um, vm) {
                if let Some(r) = run.take() {
                    rects.push([r[0], r[1], vw[0], vw[1]]);
                }
            } else {
                run = Some(run.map_or([uw[0], uw[1]], |r| [r[0], uw[1]]));
            }
        }
        if let Some(r) = run {
            rects.push([r[0], r[1], vw[0], vw[1]]);
        }
    }
    // Stack rows with the same u-span into one box.
    let mut merged: Vec<Rect> = Vec::new();
    for r in rects {
        if let Some(m) = merged.iter_mut().find(|m| m[0] == r[0] && m[1] == r[1] && (m[3] - r[2]).abs() < 1e-12) {
            m[3] = r[3];
        } else {
            merged.push(r);
        }
    }
    merged
        .iter()
        .enumerate()
        .map(|(k, r)| {
            let (min, max) = match normal {
                Normal::Z => ([r[0], r[2], n[0]], [r[1], r[3], n[1]]),
                Normal::Y => ([r[0], n[0], r[2]], [r[1], n[1], r[3]]),
                Normal::X => ([n[0], r[0], r[2]], [n[1], r[1], r[3]]),
            };
            let name = if merged.len() == 1 { name.to_string() } else { format!("{name}_{k}") };
            Slab { name, min, max }
        })
        .collect()
}

/// A closed box shell: outer half-extents `hx`, `hy`, height `h` (floor at z 0..WALL_M),
/// walls of [`WALL_M`], and a lid (z `h − WALL_M .. h`) with `lid_holes` (x, y rects) unless
/// `lid` is false. Wall holes are given per wall in that wall's (u, v).
struct Shell {
    hx: f64,
    hy: f64,
    h: f64,
    lid: bool,
    lid_holes: Vec<Rect>,
    /// Holes in the −x wall, in (y, z).
    minus_x_holes: Vec<Rect>,
}

impl Shell {
    fn slabs(&self) -> Vec<Slab> {
        let (hx, hy, h, w) = (self.hx, self.hy, self.h, WALL_M);
        let top = if self.lid { h - w } else { h };
        let mut s = plate("floor", Normal::Z, [0.0, w], [-hx, hx, -hy, hy], &[]);
        s.extend(plate("wall_mx", Normal::X, [-hx, -hx + w], [-hy, hy, w, top], &self.minus_x_holes));
        s.extend(plate("wall_px", Normal::X, [hx - w, hx], [-hy, hy, w, top], &[]));
        s.extend(plate("wall_my", Normal::Y, [-hy, -hy + w], [-hx + w, hx - w, w, top], &[]));
        s.extend(plate("wall_py", Normal::Y, [hy - w, hy], [-hx + w, hx - w, w, top], &[]));
        if self.lid {
            s.extend(plate("lid", Normal::Z, [h - w, h], [-hx, hx, -hy, hy], &self.lid_holes));
        }
        s
    }
}

/// Part 1: an open box (no lid), one wide opening.
fn part1() -> Part {
    let shell = Shell { hx: 0.15, hy: 0.15, h: 0.13, lid: false, lid_holes: vec![], minus_x_holes: vec![] };
    Part { name: "part1".into(), about: "open box, one wide opening", slabs: shell.slabs() }
}

/// The slot every narrow lid opening uses: 0.115 m along x (the 0.08 m foot plus 1.75 cm
/// each end), `width` along y, centred on (0, `yc`).
fn slot(yc: f64, width: f64) -> Rect {
    [-0.0575, 0.0575, yc - 0.5 * width, yc + 0.5 * width]
}

/// Part 2: a closed box whose lid has one slot: the tool enters with its foot along the slot
/// and turns inside, under the lid.
fn part2() -> Part {
    let shell = Shell { hx: 0.13, hy: 0.13, h: 0.14, lid: true, lid_holes: vec![slot(0.0, 0.06)], minus_x_holes: vec![] };
    Part { name: "part2".into(), about: "closed box, one slot in the lid, room to turn inside", slabs: shell.slabs() }
}

/// Part 3: region A under a large hole, region B under a small slot, joined inside by a
/// window at the bottom of the partition between them (y 0.04..0.05).
fn part3() -> Part {
    let shell = Shell {
        hx: 0.11,
        hy: 0.18,
        h: 0.14,
        lid: true,
        lid_holes: vec![[-0.07, 0.07, -0.15, 0.025], slot(0.11, 0.055)],
        minus_x_holes: vec![],
    };
    let mut slabs = shell.slabs();
    slabs.extend(plate("partition", Normal::Y, [0.04, 0.05], [-0.10, 0.10, WALL_M, 0.13], &[[-0.06, 0.06, 0.0, 0.07]]));
    Part { name: "part3".into(), about: "large hole and small hole, regions joined inside", slabs }
}

/// Part 4: regions A | B | C along y. A and B have lid openings; C has none and is reached
/// only through B's partition window; A and B are joined by a slit narrower than the tool.
fn part4() -> Part {
    let shell = Shell {
        hx: 0.11,
        hy: 0.21,
        h: 0.14,
        lid: true,
        lid_holes: vec![[-0.07, 0.07, -0.185, -0.09], [-0.07, 0.07, -0.045, 0.055]],
        minus_x_holes: vec![],
    };
    let mut slabs = shell.slabs();
    let c = 0.5 * PART4_CHANNEL_WIDTH_M;
    slabs.extend(plate("partition_ab", Normal::Y, [-0.07, -0.06], [-0.10, 0.10, WALL_M, 0.13], &[[-c, c, 0.0, 0.13]]));
    slabs.extend(plate("partition_bc", Normal::Y, [0.07, 0.08], [-0.10, 0.10, WALL_M, 0.13], &[[-0.06, 0.06, 0.0, 0.07]]));
    Part { name: "part4".into(), about: "three regions, one reached only through another, a channel the tool cannot pass", slabs }
}

/// Part 5: a small cup whose lid has one narrow slot (the physical part with one entry).
fn part5() -> Part {
    let shell = Shell { hx: 0.08, hy: 0.08, h: 0.12, lid: true, lid_holes: vec![slot(0.0, 0.055)], minus_x_holes: vec![] };
    Part { name: "part5".into(), about: "small cup, one narrow slot", slabs: shell.slabs() }
}

/// Part 6's pedestal height (m): the box stands on a block so the side window is at a
/// height a horizontal tool reaches comfortably.
pub const PART6_PEDESTAL_M: f64 = 0.12;

/// Part 6: a small box on a pedestal with two entries: a window in the wall facing the
/// robot (−x) and a slot in the lid.
fn part6() -> Part {
    let shell = Shell {
        hx: 0.09,
        hy: 0.09,
        h: 0.16,
        lid: true,
        lid_holes: vec![slot(0.0, 0.06)],
        minus_x_holes: vec![[-0.03, 0.03, 0.035, 0.145]],
    };
    let mut slabs = vec![Slab { name: "pedestal".into(), min: [-0.06, -0.06, 0.0], max: [0.06, 0.06, PART6_PEDESTAL_M] }];
    slabs.extend(shell.slabs().into_iter().map(|mut s| {
        s.min[2] += PART6_PEDESTAL_M;
        s.max[2] += PART6_PEDESTAL_M;
        s
    }));
    Part { name: "part6".into(), about: "small box on a pedestal, a side window and a lid slot", slabs }
}

/// The six parts, in order.
pub fn parts() -> Vec<Part> {
    vec![part1(), part2(), part3(), part4(), part5(), part6()]
}

/// The OBJ text of a part: one object (`o`/`g`) per slab (8 vertices, 12 outward triangles).
pub fn obj_text(part: &Part) -> String {
    let mut s = format!("# {}: {} (generated by planner::p2p::suite::parts; do not edit)\n", part.name, part.about);
    let mut base = 1;
    for slab in &part.slabs {
        // mesh-loader starts a new object at `g` (not at `o`): write both.
        let _ = writeln!(s, "o {0}\ng {0}", slab.name);
        for k in 0..8 {
            let c = |axis: usize| if k >> axis & 1 == 1 { slab.max[axis] } else { slab.min[axis] };
            let _ = writeln!(s, "v {} {} {}", fmt(c(0)), fmt(c(1)), fmt(c(2)));
        }
        // Corner k has bit 0 = x, bit 1 = y, bit 2 = z; faces counter-clockwise seen from outside.
        for f in [[0, 2, 3, 1], [4, 5, 7, 6], [0, 1, 5, 4], [2, 6, 7, 3], [0, 4, 6, 2], [1, 3, 7, 5]] {
            let [a, b, c, d] = f.map(|i| i + base);
            let _ = writeln!(s, "f {a} {b} {c}\nf {a} {c} {d}");
        }
        base += 8;
    }
    s
}

/// A coordinate with at most 6 decimals (the parts are laid out in 0.5 mm steps).
fn fmt(v: f64) -> String {
    let r = (v * 1e6).round() / 1e6;
    let t = format!("{r:.6}");
    let t = t.trim_end_matches('0').trim_end_matches('.');
    if t == "-0" { "0".to_string() } else { t.to_string() }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Volume of a part's slabs, and the check that no two slabs overlap (pieces are disjoint
    /// boxes, so the convex hulls the world uses are exactly the part).
    #[test]
    fn slabs_are_disjoint_and_openings_stay_open() {
        for p in parts() {
            for (i, a) in p.slabs.iter().enumerate() {
                assert!((0..3).all(|k| a.max[k] - a.min[k] > 1e-6), "{} {} is degenerate", p.name, a.name);
                for b in &p.slabs[i + 1..] {
                    let overlap = (0..3).all(|k| a.min[k] < b.max[k] - 1e-9 && b.min[k] < a.max[k] - 1e-9);
                    assert!(!overlap, "{}: {} and {} overlap", p.name, a.name, b.name);
                }
            }
        }
        // The point at the centre of part 2's slot, at lid height, is in no slab.
        let p2 = part2();
        let inside = |s: &Slab, q: [f64; 3]| (0..3).all(|k| q[k] > s.min[k] && q[k] < s.max[k]);
        assert!(!p2.slabs.iter().any(|s| inside(s, [0.0, 0.0, 0.135])));
        assert!(p2.slabs.iter().any(|s| inside(s, [0.1, 0.1, 0.135])), "the lid is there off the slot");
    }

    /// A plate with one central hole becomes four boxes whose area is the plate's minus the hole's.
    #[test]
    fn plate_area_is_outer_minus_holes() {
        let s = plate("p", Normal::Z, [0.0, 0.01], [-1.0, 1.0, -1.0, 1.0], &[[-0.5, 0.5, -0.25, 0.25]]);
        let area: f64 = s.iter().map(|b| (b.max[0] - b.min[0]) * (b.max[1] - b.min[1])).sum();
        assert!((area - (4.0 - 0.5)).abs() < 1e-12, "{area}");
        assert_eq!(s.len(), 4);
    }
}
