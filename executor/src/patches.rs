//! Process trials on the simulated cell: a fresh patch of the part for every trial, and its
//! measurement afterwards (chapter 7's experiments, physics in the `process_sim` crate).
//!
//! A trial starts with impedance parameters of a new, non-zero `trial_id`: from then on the
//! simulator sands or scrubs a patch of the part wherever the tool touches it. Free-motion
//! parameters of the same trial lift the tool between strokes (the patch stays, and cools);
//! parameters of another trial or of none (`trial_id` 0, as `ProcessParams::free()`) end it. Creating a patch allocates and measuring one filters
//! profiles, so neither runs in the loop: a worker thread keeps [`PatchLink::fresh`] stocked
//! a few patches ahead, takes finished ones from [`PatchLink::used`], measures them like the
//! cell's sensor would (profilometer, camera) and hands a [`Feedback`] with
//! [`flags::MEASUREMENT`] to telemetry, which publishes it. The loop only moves boxes
//! between lock-free queues.
//!
//! Patch seeds are `seed + k` for the k-th patch made, so a run of trials is repeatable.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use crossbeam_queue::ArrayQueue;
use shared::msg::{Feedback, Header, flags};
use shared::process::ProcessKind;

use process_sim::scrubbing::{ScrubbingConfig, StainPatch};
use process_sim::{ContactForce, ToolState, sanding};

/// One patch of the part.
pub enum Patch {
    /// A sanding patch (height field, heat).
    Sanding(Box<sanding::SandingPatch>),
    /// A scrubbing patch (stain, substrate).
    Scrubbing(Box<StainPatch>),
}

impl core::fmt::Debug for Patch {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            Patch::Sanding(_) => "Patch::Sanding",
            Patch::Scrubbing(_) => "Patch::Scrubbing",
        })
    }
}

impl Patch {
    /// Makes a fresh patch (allocates: never in the loop).
    pub fn new(kind: ProcessKind, seed: u64) -> Result<Patch, String> {
        match kind {
            ProcessKind::Sanding => sanding::SandingPatch::new(&sanding::SandingConfig::default(), seed)
                .map(|p| Patch::Sanding(Box::new(p)))
                .map_err(|e| e.to_string()),
            ProcessKind::Scrubbing => StainPatch::new(&ScrubbingConfig::default(), seed)
                .map(|p| Patch::Scrubbing(Box::new(p)))
                .map_err(|e| e.to_string()),
        }
    }

    /// Where the patch handles contact, in the patch frame: [[x_min, x_max], [y_min, y_max]]
    /// (m). Sanding: the height field, x from 0 along the strokes, y centred; scrubbing: the
    /// stain square, centred, grown by the pad radius (the pad rubs the substrate around it).
    pub fn bounds_m(&self) -> [[f64; 2]; 2] {
        match self {
            Patch::Sanding(p) => {
                let c = p.config();
                [[0.0, c.patch_length_m], [-0.5 * c.patch_width_m, 0.5 * c.patch_width_m]]
            }
            Patch::Scrubbing(p) => {
                let c = p.config();
                let h = 0.5 * c.stain_size_m + c.pad_radius_m;
                [[-h, h], [-h, h]]
            }
        }
    }

    /// Pass `k` (from 0) of the trial begins, after a lift: sanding fits a new sheet when the
    /// model's grit schedule changes grit there (`grit_by_pass_um`; P800 for passes 1–3,
    /// P1200 for 4–6, PROCESS_MODEL.md §5.3). Real-time safe.
    pub fn begin_pass(&mut self, k: usize) {
        if let Patch::Sanding(p) = self
            && k > 0
        {
            let g = p.config().grit_by_pass_um;
            let (now, before) = (g[k.min(g.len() - 1)], g[(k - 1).min(g.len() - 1)]);
            if now != before {
                p.new_sheet(now);
            }
        }
    }

    /// One contact step (real-time safe).
    pub fn step(&mut self, dt_s: f64, tool: &ToolState, spindle_rpm: f64) -> ContactForce {
        match self {
            Patch::Sanding(p) => p.step(dt_s, tool, spindle_rpm),
            Patch::Scrubbing(p) => p.step(dt_s, tool),
        }
    }
}

/// A patch whose trial is over.
#[derive(Debug)]
pub struct TrialDone {
    /// The trial (ProcessParams' `trial_id`).
    pub trial_id: u64,
    /// The patch seed.
    pub seed: u64,
    /// The patch as the trial left it.
    pub patch: Patch,
}

/// The queues between the loop and the worker.
#[derive(Debug, Clone)]
pub struct PatchLink {
    /// Fresh patches with their seeds, made ahead of time.
    pub fresh: Arc<ArrayQueue<(u64, Patch)>>,
    /// Finished trials to measure.
    pub used: Arc<ArrayQueue<TrialDone>>,
    /// Measurements for telemetry to publish.
    pub measured: Arc<ArrayQueue<Feedback>>,
}

/// Fresh patches kept ready.
pub const AHEAD: usize = 2;

impl PatchLink {
    /// Empty queues.
    pub fn new() -> PatchLink {
        PatchLink {
            fresh: Arc::new(ArrayQueue::new(AHEAD)),
            used: Arc::new(ArrayQueue::new(8)),
            measured: Arc::new(ArrayQueue::new(8)),
        }
    }
}

impl Default for PatchLink {
    fn default() -> Self {
        Self::new()
    }
}

/// Measures a finished trial into a feedback message.
pub fn measure(done: &TrialDone) -> Feedback {
    let mut fb = Feedback { header: Header::new(0, crate::rt::now_ns()), ..Feedback::default() };
    fb.header.trial_id = done.trial_id;
    fb.flags = flags::MEASUREMENT;
    // The sensor's own noise is seeded from the patch, so a re-measurement repeats.
    let seed = done.seed ^ 0x6d65_6173; // "meas"
    match &done.patch {
        Patch::Sanding(p) => {
            let m = p.measure(seed);
            fb.ra_before_m = p.config().initial_ra_m;
            fb.ra_after_m = m.ra_m;
            fb.peak_temperature_c = m.peak_temp_c;
            fb.duration_s = p.time_s();
            if m.burnt {
                fb.flags |= flags::BURN;
            }
        }
        Patch::Scrubbing(p) => {
            let m = p.measure(seed);
            fb.cleaned_fraction = m.cleaned_fraction.clamp(0.0, 1.0);
            fb.damaged_fraction = m.damaged_fraction.clamp(0.0, 1.0);
            fb.peak_temperature_c = 0.0;
            fb.duration_s = p.time_s();
            if m.damaged {
                fb.flags |= flags::DAMAGE;
            }
        }
    }
    fb
}

/// The worker: keeps `fresh` stocked and measures `used` until `stop`.
pub fn worker(kind: ProcessKind, seed: u64, link: PatchLink, stop: Arc<AtomicBool>) -> Result<(), String> {
    let mut made = 0u64;
    while !stop.load(Ordering::Relaxed) {
        while !link.fresh.is_full() {
            let s = seed.wrapping_add(made);
            let p = Patch::new(kind, s).map_err(|e| format!("{kind} patch of seed {s}: {e}"))?;
            tracing::debug!("executor: {kind} patch of seed {s} ready");
            made += 1;
            if link.fresh.push((s, p)).is_err() {
                break;
            }
        }
        while let Some(done) = link.used.pop() {
            let fb = measure(&done);
            tracing::debug!("executor: trial {} on the patch of seed {} measured", done.trial_id, done.seed);
            let _ = link.measured.push(fb);
        }
        std::thread::sleep(std::time::Duration::from_millis(2));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_grit_schedule_fits_a_finer_sheet_at_pass_four() {
        let Patch::Sanding(p) = Patch::new(ProcessKind::Sanding, 1).unwrap() else { panic!() };
        let c = *p.config();
        let k0 = p.preston_per_pa();
        let mut patch = Patch::Sanding(p);
        for k in 1..3 {
            patch.begin_pass(k);
        }
        let Patch::Sanding(p) = &patch else { panic!() };
        assert_eq!(p.preston_per_pa(), k0, "passes 2 and 3 keep the P800 sheet");
        patch.begin_pass(3);
        let Patch::Sanding(p) = &patch else { panic!() };
        // K_p ∝ grit × the new sheet's own lognormal factor.
        let ratio = p.preston_per_pa() / k0 / (c.grit_by_pass_um[3] / c.grit_by_pass_um[0]);
        assert!(ratio != 1.0 && (0.5..2.0).contains(&ratio), "P1200 from pass 4: {ratio}");
        // Scrubbing has no schedule; past the last pass nothing changes.
        let mut s = Patch::new(ProcessKind::Scrubbing, 1).unwrap();
        s.begin_pass(3);
        patch.begin_pass(9);
    }
}
