//! The evaluation's tables: per-method summaries (medians and ranges, rates with confidence
//! intervals) and their Markdown, CSV and JSON forms.
//!
//! A sampled planner's single run is not a result, so lengths and times are reported as the
//! median and range over runs; rates come with a Wilson 95% interval, which stays inside
//! [0, 1] and is honest at 0% and 100%, where the normal approximation collapses.

use serde::{Deserialize, Serialize};

use super::{Case, EvalPlan, Method, RunOutcome, RunRecord};
use crate::sim::geometry::Real;
pub use crate::stats::{Stat, median, wilson_interval};

/// One method's results over all cases and runs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MethodSummary {
    /// The method.
    pub method: Method,
    /// Runs made.
    pub runs: usize,
    /// Runs that arrived.
    pub successes: usize,
    /// Runs that collided.
    pub collisions: usize,
    /// Runs that timed out.
    pub timeouts: usize,
    /// Runs whose planner found no path.
    pub no_plan: usize,
    /// Success fraction.
    pub success_rate: Real,
    /// Wilson 95% interval of the success fraction.
    pub success_ci95: (Real, Real),
    /// Driven length over successful runs, metres.
    pub driven_length: Stat,
    /// Arrival time over successful runs, seconds.
    pub arrival_time_s: Stat,
    /// Corners of the driven trajectory over successful runs.
    pub corners: Stat,
    /// Smallest robot-to-obstacle gap over successful runs, metres.
    pub min_clearance: Stat,
    /// Driven length over the shortest path's, successful runs.
    pub length_ratio: Stat,
    /// Planned path length over solved plans, metres.
    pub planned_length: Stat,
}

impl MethodSummary {
    fn new(method: Method, records: &[&RunRecord]) -> Self {
        let count = |o: RunOutcome| records.iter().filter(|r| r.outcome == o).count();
        let ok: Vec<&&RunRecord> = records.iter().filter(|r| r.outcome == RunOutcome::Success).collect();
        let stat = |f: &dyn Fn(&RunRecord) -> Option<Real>| Stat::of(ok.iter().filter_map(|r| f(r)).collect());
        let successes = ok.len();
        let runs = records.len();
        Self {
            method,
            runs,
            successes,
            collisions: count(RunOutcome::Collision),
            timeouts: count(RunOutcome::Timeout),
            no_plan: count(RunOutcome::NoPlan),
            success_rate: if runs > 0 { successes as Real / runs as Real } else { 0.0 },
            success_ci95: wilson_interval(successes, runs),
            driven_length: stat(&|r| Some(r.driven_length)),
            arrival_time_s: stat(&|r| Some(r.time_s)),
            corners: stat(&|r| Some(r.corners as Real)),
            min_clearance: stat(&|r| Some(r.min_clearance)),
            length_ratio: stat(&|r| r.length_ratio),
            planned_length: Stat::of(records.iter().filter_map(|r| r.planned_length).collect()),
        }
    }
}

/// Everything an evaluation measured, deterministic for given inputs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Report {
    /// Map name.
    pub map: String,
    /// `query` (one case, several planner seeds) or `scenarios` (many cases, one run each).
    pub mode: String,
    /// Master seed.
    pub seed: u64,
    /// Planner seeds per case.
    pub runs_per_case: usize,
    /// Unseen obstacles per case.
    pub unseen_per_case: usize,
    /// The cases.
    pub cases: Vec<Case>,
    /// One summary per method, in table order.
    pub methods: Vec<MethodSummary>,
    /// Every run.
    pub records: Vec<RunRecord>,
}

impl Report {
    /// Summarises `records` per method; `scenarios` for random cases, else the query.
    pub fn new(map: &str, plan: &EvalPlan, scenarios: bool, cases: Vec<Case>, records: Vec<RunRecord>) -> Self {
        let methods = plan
            .methods
            .iter()
            .map(|&m| MethodSummary::new(m, &records.iter().filter(|r| r.method == m).collect::<Vec<_>>()))
            .collect();
        let mode = if scenarios { "scenarios" } else { "query" };
        Self {
            map: map.to_string(),
            mode: mode.to_string(),
            seed: plan.seed,
            runs_per_case: plan.runs,
            unseen_per_case: plan.unseen,
            cases,
            methods,
            records,
        }
    }

    /// Whether this is the single-query (Table I) form.
    pub fn is_query(&self) -> bool {
        self.mode == "query"
    }

    /// The table as Markdown: Table I's columns for a query, rates for scenarios.
    pub fn markdown(&self) -> String {
        let mut s = String::new();
        if self.is_query() {
            let c = &self.cases[0];
            s += &format!(
                "Map {}: ({:.2}, {:.2}) -> ({:.2}, {:.2}), {} planner seeds from seed {}{}; shortest path {:.3} m.\n\n",
                self.map,
                c.start.x,
                c.start.y,
                c.goal.x,
                c.goal.y,
                self.runs_per_case,
                self.seed,
                unseen_note(self.unseen_per_case),
                c.reference_length
            );
            s += "| Method | Success | Path length (m) | Time (s) | Corners | Min clearance (m) | Planned length (m) |\n";
            s += "|---|---|---|---|---|---|---|\n";
            for m in &self.methods {
                s += &format!(
                    "| {} | {}/{}{} | {} | {} | {} | {} | {} |\n",
                    m.method.label(),
                    m.successes,
                    m.runs,
                    failures(m),
                    m.driven_length.show(2),
                    m.arrival_time_s.show(1),
                    m.corners.show(0),
                    m.min_clearance.show(3),
                    m.planned_length.show(2),
                );
            }
            s += "\nMedian (range) over successful runs; the policy alone is deterministic and runs once.\n";
        } else {
            s += &format!(
                "Map {}: {} random start-goal pairs from seed {}{}.\n\n",
                self.map,
                self.cases.len(),
                self.seed,
                unseen_note(self.unseen_per_case)
            );
            s += "| Method | Success % [95% CI] | Collision % | Timeout % | No plan % | Length / shortest | Time (s) | Corners |\n";
            s += "|---|---|---|---|---|---|---|---|\n";
            for m in &self.methods {
                let pct = |k: usize| 100.0 * k as Real / m.runs.max(1) as Real;
                s += &format!(
                    "| {} | {:.1} [{:.1}, {:.1}] | {:.1} | {:.1} | {:.1} | {} | {} | {} |\n",
                    m.method.label(),
                    100.0 * m.success_rate,
                    100.0 * m.success_ci95.0,
                    100.0 * m.success_ci95.1,
                    pct(m.collisions),
                    pct(m.timeouts),
                    pct(m.no_plan),
                    med(&m.length_ratio, 3),
                    med(&m.arrival_time_s, 1),
                    med(&m.corners, 0),
                );
            }
            s += "\nLength, time and corners: medians over successful runs.\n";
            if let Some(note) = squeeze_note([self], &self.methods.iter().map(|m| m.method).collect::<Vec<_>>()) {
                s += &note;
            }
        }
        s
    }

    /// The table as CSV, one row per method, every summary column (both modes).
    pub fn csv(&self) -> String {
        let mut s = String::from(
            "method,runs,successes,collisions,timeouts,no_plan,success_rate,success_ci_low,success_ci_high,\
             length_median,length_min,length_max,time_median,time_min,time_max,corners_median,corners_min,\
             corners_max,clearance_median,clearance_min,clearance_max,length_ratio_median,length_ratio_min,\
             length_ratio_max,planned_length_median,planned_length_min,planned_length_max\n",
        );
        for m in &self.methods {
            s += &format!(
                "{},{},{},{},{},{},{:.4},{:.4},{:.4}",
                m.method.name(),
                m.runs,
                m.successes,
                m.collisions,
                m.timeouts,
                m.no_plan,
                m.success_rate,
                m.success_ci95.0,
                m.success_ci95.1
            );
            for st in
                [&m.driven_length, &m.arrival_time_s, &m.corners, &m.min_clearance, &m.length_ratio, &m.planned_length]
            {
                for v in [st.median, st.min, st.max] {
                    s += &v.map_or(",".to_string(), |v| format!(",{v:.4}"));
                }
            }
            s += "\n";
        }
        s
    }
}

/// How the failed runs failed, for the query table: ` (1 collision, 2 timeouts)`.
fn failures(m: &MethodSummary) -> String {
    let parts: Vec<String> = [(m.collisions, "collision"), (m.timeouts, "timeout"), (m.no_plan, "no plan")]
        .into_iter()
        .filter(|(k, _)| *k > 0)
        .map(|(k, what)| format!("{k} {what}{}", if k > 1 && what != "no plan" { "s" } else { "" }))
        .collect();
    if parts.is_empty() { String::new() } else { format!(" ({})", parts.join(", ")) }
}

/// Room a side below which a case counts as a squeeze in the tables, metres: about what DWA
/// keeps from the lidar hits it remembers (`dwa.inflation`, 0.02 by default). Lower settings
/// let DWA collide: with too few beams it does not see the corners it cuts.
pub const SQUEEZE_SPARE: Real = 0.025;

/// The tables' sentence on squeezes: how many of the cases of `reports` leave less than
/// [`SQUEEZE_SPARE`] a side on every way through ([`Case::way_spare`]), and each of
/// `methods`' successes on the others; `None` when no case measured its room.
pub fn squeeze_note<'a>(reports: impl IntoIterator<Item = &'a Report> + Clone, methods: &[Method]) -> Option<String> {
    let squeezed = |r: &Report, case: usize| r.cases.get(case).and_then(|c| c.way_spare).map(|w| w < SQUEEZE_SPARE);
    let (mut measured, mut squeezes) = (0, 0);
    for r in reports.clone() {
        for case in 0..r.cases.len() {
            if let Some(s) = squeezed(r, case) {
                measured += 1;
                squeezes += usize::from(s);
            }
        }
    }
    if measured == 0 {
        return None;
    }
    let per_method: Vec<String> = methods
        .iter()
        .map(|&m| {
            let (mut ok, mut runs) = (0, 0);
            for r in reports.clone() {
                for rec in r.records.iter().filter(|x| x.method == m && squeezed(r, x.case) == Some(false)) {
                    runs += 1;
                    ok += usize::from(rec.outcome == RunOutcome::Success);
                }
            }
            format!("{} {ok}/{runs}", m.label())
        })
        .collect();
    Some(format!(
        "Squeezes: {squeezes} of {measured} cases leave less than {} cm a side on every way through the driven \
         world (`way_spare` in results.json). Successful runs on the other cases: {}.\n",
        100.0 * SQUEEZE_SPARE,
        per_method.join(", ")
    ))
}

fn unseen_note(n: usize) -> String {
    if n == 0 { String::new() } else { format!(", {n} unseen obstacles per case") }
}

fn med(st: &Stat, digits: usize) -> String {
    st.median.map_or("-".to_string(), |m| format!("{m:.digits$}"))
}

/// Wall-clock planning time of one method (machine- and load-dependent, so kept out of the
/// deterministic report).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Timing {
    /// The method.
    pub method: Method,
    /// Planning time over the runs that planned, seconds (roadmap build included).
    pub planning_time_s: Stat,
    /// Each run's planning time, seconds, as `(case, run, seconds)`.
    pub runs: Vec<(usize, usize, Real)>,
}

/// Planning times of the planned methods among `methods`.
pub fn timings(methods: &[Method], records: &[RunRecord]) -> Vec<Timing> {
    methods
        .iter()
        .filter(|m| m.planner().is_some())
        .map(|&method| {
            let runs: Vec<(usize, usize, Real)> = records
                .iter()
                .filter(|r| r.method == method)
                .filter_map(|r| r.planning_time_s.map(|t| (r.case, r.run, t)))
                .collect();
            Timing { method, planning_time_s: Stat::of(runs.iter().map(|r| r.2).collect()), runs }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn median_and_range() {
        let s = Stat::of(vec![3.0, 1.0, 2.0, 10.0]);
        assert_eq!((s.n, s.median, s.min, s.max), (4, Some(2.5), Some(1.0), Some(10.0)));
        assert_eq!(s.show(1), "2.5 (1.0-10.0)");
        assert_eq!(Stat::of(vec![2.0, 2.0]).show(2), "2.00");
        assert_eq!(Stat::of(vec![]).show(2), "-");
        assert_eq!(median(vec![5.0, 1.0, 3.0]), Some(3.0));
    }

    #[test]
    fn wilson_matches_known_values() {
        // 95 of 100: the textbook Wilson interval is [0.8882, 0.9785].
        let (lo, hi) = wilson_interval(95, 100);
        assert!((lo - 0.8882).abs() < 5e-4 && (hi - 0.9785).abs() < 5e-4, "{lo} {hi}");
        // All successes: the upper end is 1 and the lower end is well below it.
        let (lo, hi) = wilson_interval(10, 10);
        assert!((hi - 1.0).abs() < 1e-12 && (lo - 0.7225).abs() < 5e-4, "{lo}");
        assert_eq!(wilson_interval(0, 0), (0.0, 1.0));
    }
}
