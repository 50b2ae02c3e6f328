//! A learning session on the cell (the main job; `planner learn --closed-loop PROCESS`): the
//! chapter 7 learner's experiments as trials on the executor, every trial appended to the
//! experiment file the moment it is measured, a resumed session repeating none, then the
//! parameters found confirmed on fresh patches, and the session's reports.
//!
//! Trials scatter from patch to patch, so the learner runs in its noisy mode
//! (`learn::Noise`): the parameters it reports are its *recommendation*, the best tested
//! point predicted to meet every constraint on the next patch with probability ≥ 1 − α
//! (`[learn] alpha`), not the luckiest trial. The confirmation trials are experiments like
//! the others (phase `confirm`, in the experiment file): after them the learner recommends
//! again, with what they measured.
//!
//! A trial the executor faults (a tracking error, a force limit) is recorded as infeasible and
//! the session goes on; three faulted trials in a row end it (the cell, not the parameters, is
//! then what is wrong). When the executor dies (killed, crashed): if the session started it,
//! the trial in flight is recorded as faulted the same way, the executor is started again
//! (at most [`MAX_EXECUTOR_RESTARTS`] times a session, each logged) and the session goes on;
//! if someone else runs it, the session waits for a new one (`executor_timeout_s`) and runs the
//! trial again from where that one's robot is.
//!
//! Owns: the session's loop, its files and its report. The method is `learn`'s, the trials
//! [`super::trial`]'s, the link `link`'s.

use std::path::{Path, PathBuf};
use std::time::Instant;

use serde::{Deserialize, Serialize};
use shared::process::ProcessKind;

use super::problem::ProcessProblem;
use super::report::{outcome_text, point_text, run_markdown};
use super::trial::{FIRST_TRIAL, TrialMeasurement, TrialRecord, plan_trial};
use super::{Job, JobError};
use crate::learn::Store;
use crate::learn::{self, Event};
use crate::learn::{
    Experiment, LearnError, Learner, Oracle, Outcome, Phase, Recommendation, Settings, StopReason, convergence_svg,
};
use crate::link::{
    Approach, ConnectError, ConnectOptions, ExecError, ExecOptions, ExecutorChild, Link, OnLost, Until, connect, run_moves,
};

/// Faulted trials in a row after which a session ends.
pub const MAX_FAULTS_IN_A_ROW: usize = 3;
/// Restarts of the executor a session started, after which its death ends the session.
pub const MAX_EXECUTOR_RESTARTS: usize = 3;

/// How to run a session.
#[derive(Debug, Clone)]
pub struct SessionOptions {
    /// The process to learn.
    pub process: ProcessKind,
    /// Trials, the design included.
    pub budget: usize,
    /// Seed of the learner's random choices.
    pub seed: u64,
    /// Simulated time per wall time of an executor the session starts.
    pub speedup: f64,
    /// The experiment file (default: `OUT/closed-loop-PROCESS.experiments.jsonl`).
    pub store: Option<PathBuf>,
    /// Start over: move an existing experiment file aside.
    pub fresh: bool,
    /// Output folder.
    pub out_dir: PathBuf,
    /// Fresh patches to confirm the parameters found on (0: none).
    pub confirm: usize,
    /// How to reach (or start) the executor.
    pub connect: ConnectOptions,
    /// How long to wait for an executor to appear or come back (s).
    pub executor_timeout_s: f64,
    /// The learner's settings.
    pub settings: Settings,
}

/// Fresh-patch trials that confirm the main job's result.
pub const CONFIRM_TRIALS: usize = 3;

impl SessionOptions {
    /// The job's own session (its `[learn]`): what the main job runs.
    pub fn of_job(job: &Job, connect: ConnectOptions) -> SessionOptions {
        let l = &job.config.learn;
        SessionOptions {
            process: l.process,
            budget: l.budget,
            seed: 0,
            speedup: l.speedup,
            store: None,
            fresh: false,
            out_dir: PathBuf::from("out/learn"),
            confirm: CONFIRM_TRIALS,
            connect,
            executor_timeout_s: 15.0,
            settings: Settings::default(),
        }
    }

    /// The experiment file.
    pub fn store_path(&self) -> PathBuf {
        self.store.clone().unwrap_or_else(|| self.out_dir.join(format!("closed-loop-{}.experiments.jsonl", self.process)))
    }
}

/// Why a session could not go on.
#[derive(Debug)]
pub enum SessionError {
    /// Bad options or job settings (names the field and value).
    Config(String),
    /// No executor could be reached or started.
    Connect(ConnectError),
    /// The experiment file cannot be used (or the learner's spec is bad).
    Learn(LearnError),
    /// A trial could not run (its id and why).
    Trial(u64, ExecError),
    /// A trial could not be planned.
    Plan(u64, JobError),
    /// Too many trials in a row were stopped by a fault (the last one's).
    Faults(usize, String),
    /// The executor the session started died again after this many restarts, or could not
    /// be started again (why).
    ExecutorDied(usize, String),
    /// Writing a report failed.
    Io(PathBuf, std::io::Error),
    /// Interrupted by a signal; what was measured is kept.
    Interrupted,
}

impl core::fmt::Display for SessionError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::Config(e) => f.write_str(e),
            Self::Connect(e) => write!(f, "{e}"),
            Self::Learn(e) => write!(f, "{e}"),
            Self::Trial(id, e) => write!(f, "trial {id}: {e}"),
            Self::Plan(id, e) => write!(f, "trial {id}: planning: {e}"),
            Self::Faults(n, last) => {
                write!(f, "{n} trials in a row were stopped by a fault (last: {last}); is the cell all right?")
            }
            Self::ExecutorDied(n, why) => {
                write!(f, "the executor this session started died after {n} restart(s): {why}; see its log")
            }
            Self::Io(p, e) => write!(f, "{}: {e}", p.display()),
            Self::Interrupted => f.write_str("interrupted"),
        }
    }
}

impl core::error::Error for SessionError {}

/// The best trial of a session.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct BestTrial {
    /// Its point.
    pub point: Vec<f64>,
    /// Its objective.
    pub f: f64,
    /// Its trial number in the session (1-based).
    pub trial: usize,
}

/// The parameters found, run again on fresh patches.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Confirmation {
    /// The point.
    pub point: Vec<f64>,
    /// Its trials.
    pub trials: Vec<TrialRecord>,
}

impl Confirmation {
    /// How many of the trials met every constraint.
    pub fn passed(&self) -> usize {
        self.trials.iter().filter(|t| t.g.iter().all(|v| *v >= 0.0)).count()
    }
}

/// What a session did (also `closed-loop-PROCESS.json`).
#[derive(Debug, Clone, Serialize)]
pub struct SessionReport {
    /// The process.
    pub process: ProcessKind,
    /// The problem learnt.
    pub problem: ProcessProblem,
    /// Why the learner stopped.
    pub stop: String,
    /// Experiments in the file (resumed ones included).
    pub experiments: usize,
    /// Experiments resumed from the file.
    pub resumed: usize,
    /// The best feasible single trial (one patch's luck; see `recommendation`).
    pub best: Option<BestTrial>,
    /// The parameters the session recommends, after the confirmation.
    pub recommendation: Option<Recommendation>,
    /// The recommendation meets every constraint on the next patch with probability ≥ 1 − α.
    pub alpha: f64,
    /// The trials run in this session.
    pub trials_this_run: Vec<TrialRecord>,
    /// The confirmation of the best trial.
    pub confirmation: Option<Confirmation>,
    /// The experiment file.
    pub store: String,
    /// Trials stopped by a fault (recorded as infeasible).
    pub faulted_trials: usize,
}

/// The files a session wrote.
#[derive(Debug, Clone)]
pub struct SessionFiles {
    /// Markdown: the parameters found and every trial.
    pub markdown: PathBuf,
    /// The convergence plot.
    pub svg: PathBuf,
    /// The report as JSON.
    pub json: PathBuf,
    /// The experiment file.
    pub store: PathBuf,
}

/// What a session reports while it runs.
#[derive(Debug)]
pub enum Progress<'a> {
    /// Resuming from this many trials in the file.
    Resumed(usize, &'a Path),
    /// Opening the file repaired it (what, with the byte offset).
    Repaired(&'a str, &'a Path),
    /// A trial ended: its record, the learner's experiment, the budget and the learner's
    /// recommendation as of proposing it.
    Trial(&'a TrialRecord, &'a Experiment, usize, Option<&'a Recommendation>),
    /// The confirmation starts (trial, patches; `true`: read from an earlier run instead).
    Confirming(usize, usize, bool),
    /// A confirmation trial ended.
    Confirmed(&'a TrialRecord),
}

/// Trials on the cell behind a link.
struct CellOracle<'a> {
    problem: &'a ProcessProblem,
    job: &'a Job,
    link: &'a mut Link,
    opts: ExecOptions,
    interrupted: &'a dyn Fn() -> bool,
    next_trial: u64,
    trials: &'a std::cell::RefCell<Vec<TrialRecord>>,
    faults_in_a_row: usize,
    faulted: usize,
    /// The executor the session started (restarted when it dies), if it started one.
    child: Option<ExecutorChild>,
    /// The error that ended the session, kept typed (the learner sees it as an oracle error).
    failure: Option<SessionError>,
}

impl CellOracle<'_> {
    fn fail(&mut self, e: SessionError) -> LearnError {
        let text = e.to_string();
        self.failure = Some(e);
        LearnError::Oracle(text)
    }

    /// Starts the session's own executor again after it died (`why`); the session's failure
    /// when it cannot or has died too often.
    fn restart_executor(&mut self, why: &str) -> Result<(), LearnError> {
        let Some(child) = self.child.as_mut() else { return Ok(()) };
        let done = child.restarts();
        if done >= MAX_EXECUTOR_RESTARTS {
            return Err(self.fail(SessionError::ExecutorDied(done, why.to_string())));
        }
        match child.restart() {
            Ok(n) => {
                tracing::warn!(
                    "learn: the executor died ({why}); started it again (restart {n} of at most {MAX_EXECUTOR_RESTARTS}, pid {})",
                    child.id()
                );
                Ok(())
            }
            Err(e) => Err(self.fail(SessionError::ExecutorDied(done, format!("{why}; starting it again failed: {e}")))),
        }
    }

    /// The record of a trial a fault (or the executor's death) stopped: infeasible, nothing
    /// measured. Ends the session after [`MAX_FAULTS_IN_A_ROW`].
    fn faulted_trial(&mut self, trial_id: u64, x: &[f64], feed_mps: f64, why: String) -> Result<TrialRecord, LearnError> {
        self.faults_in_a_row += 1;
        self.faulted += 1;
        if self.faults_in_a_row >= MAX_FAULTS_IN_A_ROW {
            return Err(self.fail(SessionError::Faults(self.faults_in_a_row, why)));
        }
        Ok(TrialRecord {
            trial_id,
            point: x.to_vec(),
            feed_mps,
            measurement: TrialMeasurement {
                trial_id,
                ra_before_m: f64::NAN,
                ra_after_m: f64::NAN,
                peak_temperature_c: f64::NAN,
                cleaned_fraction: f64::NAN,
                damaged_fraction: f64::NAN,
                burnt: false,
                damaged: false,
            },
            force_mean_n: f64::NAN,
            raster_s: 0.0,
            g: vec![-1.0; 2],
            fault: Some(why),
        })
    }

    /// Runs one trial at `x`: its record, or `None` when a fault stopped it.
    fn trial(&mut self, x: &[f64]) -> Result<TrialRecord, LearnError> {
        // Our executor died between trials (nothing was in flight): start it again.
        if let Some(c) = self.child.as_mut()
            && !c.running()
        {
            self.restart_executor("it ended between trials")?;
        }
        let trial_id = self.next_trial;
        self.next_trial += 1;
        let plan = match plan_trial(self.job, self.problem, x, trial_id) {
            Ok(p) => p,
            Err(e) => return Err(self.fail(SessionError::Plan(trial_id, e))),
        };
        let feed_mps = plan.job.config.timing.tool_speed_mps;
        let approach = Approach::Checked(plan.q_start.clone(), 0.5, plan.free.clone());
        let (names, limits) = (plan.job.cell.ensemble.joint_names(), plan.job.cell.ensemble.limits());
        let ran = run_moves(
            self.link,
            names,
            limits,
            &approach,
            &plan.steps,
            Until::Finished,
            self.opts,
            self.interrupted,
            &mut |_| {},
        );
        let report = match ran {
            Ok(r) => r,
            Err(ExecError::Interrupted) => return Err(self.fail(SessionError::Interrupted)),
            Err(ExecError::Fault { reason: why, .. }) => {
                // The cell stopped the trial (tracking, force, a lost heartbeat): the point is
                // infeasible as far as this trial tells.
                return self.faulted_trial(trial_id, x, feed_mps, why);
            }
            Err(ExecError::NoExecutor(how)) if self.child.as_mut().is_some_and(|c| !c.running()) => {
                // Ours died while the trial waited for its state (before anything moved).
                let why = format!("the executor died before the trial started ({how})");
                self.restart_executor(&why)?;
                return self.faulted_trial(trial_id, x, feed_mps, why);
            }
            Err(ExecError::Lost(how)) if self.child.is_some() => {
                // Our executor died with the trial in flight: what it did is lost, the trial
                // counts as faulted, and a new executor takes the next one.
                let why = format!("the executor {how} during the trial");
                self.restart_executor(&why)?;
                return self.faulted_trial(trial_id, x, feed_mps, why);
            }
            Err(e) => return Err(self.fail(SessionError::Trial(trial_id, e))),
        };
        let Some(m) = report.measurement.filter(|m| m.trial_id == trial_id) else {
            let why = format!(
                "no measurement arrived within {} s after the retreat (does the executor simulate the process? `executor --sim-process {}`)",
                self.opts.await_measurement_s, self.problem.process
            );
            return Err(self.fail(SessionError::Trial(trial_id, ExecError::NoExecutor(why))));
        };
        self.faults_in_a_row = 0;
        let g = self.problem.constraints(&m);
        Ok(TrialRecord {
            trial_id,
            point: x.to_vec(),
            feed_mps,
            measurement: m,
            force_mean_n: report.force_mean_n,
            raster_s: report.raster_s,
            g,
            fault: None,
        })
    }
}

impl Oracle for CellOracle<'_> {
    fn objective(&mut self, points: &[Vec<f64>]) -> Result<Vec<f64>, LearnError> {
        Ok(points.iter().map(|p| self.problem.objective(p)).collect())
    }

    fn experiment(&mut self, x: &[f64]) -> Result<Outcome, LearnError> {
        let rec = self.trial(x)?;
        let g = rec.g.clone();
        self.trials.borrow_mut().push(rec);
        Ok(Outcome { f: self.problem.objective(x), g })
    }
}

/// A confirmation written by an earlier run for the same point and count, if readable.
fn read_confirmation(path: &Path, point: &[f64], n: usize) -> Option<Confirmation> {
    let c: Confirmation = serde_json::from_str(&std::fs::read_to_string(path).ok()?).ok()?;
    (c.point == point && c.trials.len() == n).then_some(c)
}

fn write_json(path: &Path, value: &impl Serialize) -> Result<(), SessionError> {
    let text = serde_json::to_string_pretty(value).map_err(|e| SessionError::Io(path.to_path_buf(), e.into()))?;
    crate::files::write_atomic(path, &text).map_err(|e| SessionError::Io(path.to_path_buf(), e))
}

/// Runs a learning session of `job` on its cell (module docs). `interrupted()` is polled;
/// `progress` hears of every trial. Writes the reports into `opts.out_dir`.
pub fn run_session(
    job: &Job,
    opts: &SessionOptions,
    interrupted: &dyn Fn() -> bool,
    progress: &mut dyn FnMut(Progress<'_>),
) -> Result<(SessionReport, SessionFiles), SessionError> {
    let started = Instant::now();
    let process = opts.process;
    let problem = ProcessProblem::from_config(process, &job.config.learn).map_err(SessionError::Config)?;
    if !(1.0..=100.0).contains(&opts.speedup) {
        return Err(SessionError::Config(format!("--speedup {} must lie in [1, 100]", opts.speedup)));
    }
    if opts.budget == 0 {
        return Err(SessionError::Config("--budget 0 must be at least 1".into()));
    }
    let store_path = opts.store_path();
    let confirm_path = opts.out_dir.join(format!("closed-loop-{process}.confirmation.json"));
    let spec = problem.spec(opts.budget, opts.seed);
    let opened = Store::open(&store_path, &spec, opts.fresh).map_err(SessionError::Learn)?;
    let mut store = opened.store;
    for r in &opened.repairs {
        progress(Progress::Repaired(r, &store_path));
    }
    let resumed = opened.experiments.len();
    if resumed > 0 {
        progress(Progress::Resumed(resumed, &store_path));
    }
    let k = format!("{}", opts.speedup);
    let extra = ["--sim-process", process.name(), "--sim-speedup", &k];
    let namespace = opts.connect.namespace.clone().unwrap_or_else(|| job.cell.config.name.clone());
    let (mut link, child) = connect(
        &job.file.relative(&job.config.cell),
        &namespace,
        &opts.connect,
        &extra,
        &format!(", simulated {process}, {}x real time", opts.speedup),
        &format!(" (it must measure the trials: --sim-process {process} on a simulator)"),
    )
    .map_err(SessionError::Connect)?;
    // Our own executor is restarted when it dies; someone else's is waited for.
    let on_lost = if child.is_some() { OnLost::End } else { OnLost::WaitForAnother };
    let exec = ExecOptions { executor_timeout_s: opts.executor_timeout_s, progress: false, await_measurement_s: 10.0, on_lost };
    let mut learner = Learner::new(spec, opts.settings.clone()).map_err(SessionError::Learn)?;
    let records = std::cell::RefCell::new(Vec::new());
    let mut oracle = CellOracle {
        problem: &problem,
        job,
        link: &mut link,
        opts: exec,
        interrupted,
        next_trial: FIRST_TRIAL + resumed as u64,
        trials: &records,
        faults_in_a_row: 0,
        faulted: 0,
        child,
        failure: None,
    };
    let budget = opts.budget;
    let ran = learn::run(&mut learner, &mut oracle, opened.experiments, &mut |e| store.append(e), &mut |l, ev| {
        if let Event::Ran(e) = ev
            && let Some(r) = records.borrow().last()
        {
            progress(Progress::Trial(r, e, budget, l.last_recommendation().as_ref()));
        }
    });
    let result = ran.and_then(|reason| {
        // Confirm the recommendation on fresh patches; what they measure is data.
        let Some(r) = learner.recommend()?.filter(|_| opts.confirm > 0 && !interrupted()) else {
            return Ok((reason, None));
        };
        let done = learner.experiments().iter().filter(|e| e.phase == Phase::Confirm && e.point == r.point).count();
        if done >= opts.confirm
            && let Some(c) = read_confirmation(&confirm_path, &r.point, opts.confirm)
        {
            progress(Progress::Confirming(r.index + 1, opts.confirm, true));
            return Ok((reason, Some(c)));
        }
        let need = opts.confirm - done.min(opts.confirm);
        progress(Progress::Confirming(r.index + 1, need, false));
        let mut trials = Vec::with_capacity(need);
        for _ in 0..need {
            let t = oracle.trial(&r.point)?;
            let e = learner.record_confirmation(&r.point, Outcome { f: problem.objective(&r.point), g: t.g.clone() })?;
            store.append(e)?;
            progress(Progress::Confirmed(&t));
            records.borrow_mut().push(t.clone());
            trials.push(t);
        }
        let c = Confirmation { point: r.point.clone(), trials };
        write_json(&confirm_path, &c).map_err(|e| oracle.fail(e))?;
        Ok((reason, Some(c)))
    });
    let failure = oracle.failure.take();
    let faulted = oracle.faulted;
    let child = oracle.child.take();
    let trials = records.into_inner();
    drop(link);
    if let Some(c) = child {
        c.stop();
    }
    let (reason, confirmation) = match result {
        Ok(r) => r,
        Err(e) => return Err(failure.unwrap_or(SessionError::Learn(e))),
    };
    // The recommendation with every trial, the confirmation's included.
    let recommendation = learner.recommend().map_err(SessionError::Learn)?;
    let ending = Ending { reason, confirmation, recommendation };
    write_reports(&problem, &learner, ending, resumed, trials, faulted, &store_path, opts, started)
}

/// How the learning ended.
struct Ending {
    reason: StopReason,
    confirmation: Option<Confirmation>,
    recommendation: Option<Recommendation>,
}

#[allow(clippy::too_many_arguments)] // one call site: the end of `run_session`
fn write_reports(
    problem: &ProcessProblem,
    learner: &Learner,
    ending: Ending,
    resumed: usize,
    trials: Vec<TrialRecord>,
    faulted_trials: usize,
    store_path: &Path,
    opts: &SessionOptions,
    started: Instant,
) -> Result<(SessionReport, SessionFiles), SessionError> {
    let process = problem.process;
    let Ending { reason, confirmation, recommendation } = ending;
    let best = learner.best().map(|b| BestTrial { point: b.point.clone(), f: b.f, trial: b.index + 1 });
    let confirmed: Vec<(bool, String)> = confirmation
        .iter()
        .flat_map(|c| &c.trials)
        .map(|t| (t.g.iter().all(|v| *v >= 0.0), outcome_text(problem, &t.measurement)))
        .collect();
    let report = SessionReport {
        process,
        problem: problem.clone(),
        stop: reason.label(),
        experiments: learner.experiments().len(),
        resumed,
        best,
        recommendation,
        alpha: problem.alpha,
        trials_this_run: trials,
        confirmation,
        store: store_path.display().to_string(),
        faulted_trials,
    };
    let dir = &opts.out_dir;
    let files = SessionFiles {
        json: dir.join(format!("closed-loop-{process}.json")),
        svg: dir.join(format!("closed-loop-{process}.svg")),
        markdown: dir.join(format!("closed-loop-{process}.md")),
        store: store_path.to_path_buf(),
    };
    write_json(&files.json, &report)?;
    let title = format!("Learning {process} parameters on the cell: {} trials", learner.experiments().len());
    let io = |p: &Path| {
        let p = p.to_path_buf();
        move |e| SessionError::Io(p, e)
    };
    crate::files::write_atomic(&files.svg, &convergence_svg(learner.experiments(), &title)).map_err(io(&files.svg))?;
    let md = run_markdown(
        problem,
        learner.experiments(),
        &reason.label(),
        started.elapsed().as_secs_f64(),
        &confirmed,
        report.recommendation.as_ref(),
    );
    crate::files::write_atomic(&files.markdown, &md).map_err(io(&files.markdown))?;
    Ok((report, files))
}

/// The session's summary for a terminal: the parameters recommended and the confirmation.
pub fn summary(report: &SessionReport, files: &SessionFiles) -> String {
    let p = &report.problem;
    let mut s = match (&report.recommendation, &report.best) {
        (Some(r), _) => format!(
            "learned {}: recommended f = {:.4} at {}; P(meets every constraint on the next patch) = {} (≥ {:.2} asked{}), {} of {} trials there passed; {} experiments; {}",
            report.process,
            r.f,
            point_text(p, &r.point),
            r.p_feasible.map_or("–".to_string(), |v| format!("{v:.3}")),
            1.0 - report.alpha,
            if r.confident { "" } else { "; not yet sure: more trials would settle it" },
            r.passed,
            r.trials,
            report.experiments,
            report.stop
        ),
        (None, Some(b)) => format!(
            "learned {}: no point is yet predicted to pass {:.0} % of patches; the best single trial: f = {:.4} at {} (trial {} of {}); {}",
            report.process,
            (1.0 - report.alpha) * 100.0,
            b.f,
            point_text(p, &b.point),
            b.trial,
            report.experiments,
            report.stop
        ),
        (None, None) => format!("learned {}: no feasible trial in {} ({})", report.process, report.experiments, report.stop),
    };
    if let Some(c) = &report.confirmation {
        let what: Vec<String> = c.trials.iter().map(|t| outcome_text(p, &t.measurement)).collect();
        s.push_str(&format!("\nconfirmed on {} of {} fresh patches: {}", c.passed(), c.trials.len(), what.join("; ")));
        if report.recommendation.as_ref().is_some_and(|r| r.point != c.point) {
            s.push_str("\nwith the confirmation's trials the learner now recommends the point above instead");
        }
    }
    s.push_str(&format!(
        "\nwrote {}, {}, {} and {}",
        files.markdown.display(),
        files.svg.display(),
        files.json.display(),
        files.store.display()
    ));
    s
}

/// One progress line per trial: "learn: 12/50 (refine) trial 1011 measured: v … → Ra …,
/// force … N | f = … feasible | recommended …".
pub fn trial_progress_line(
    problem: &ProcessProblem,
    r: &TrialRecord,
    e: &Experiment,
    budget: usize,
    recommended: Option<&Recommendation>,
) -> String {
    let best = recommended
        .map(|b| match b.p_feasible {
            Some(p) => format!("{:.4} (trial {}, P next patch {p:.2}, {}/{} passed)", b.f, b.index + 1, b.passed, b.trials),
            None => format!("{:.4} (trial {})", b.f, b.index + 1),
        })
        .unwrap_or_else(|| "none yet".into());
    let what = match &r.fault {
        Some(why) => format!("trial {} stopped by a fault at {}: {why}", r.trial_id, point_text(problem, &r.point)),
        None => format!(
            "trial {} measured: {} → {}, force {:.2} N",
            r.trial_id,
            point_text(problem, &r.point),
            outcome_text(problem, &r.measurement),
            r.force_mean_n
        ),
    };
    let phase = e.phase.name();
    format!(
        "learn: {}/{budget} ({phase}) {what} | f = {:.4} {} | recommended {best}",
        e.index + 1,
        e.f,
        if e.feasible { "feasible" } else { "infeasible" }
    )
}
