//! [`SafetyFilter`]: the filter with a choice of QP solver ([`Solver`]).

use core::fmt;

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus,
    SupportedConeT::NonnegativeConeT,
};
use nh3d_generated::{Gains, LawError, Spherical};
use nh3d_onboard::qp::N_ROWS;
use nh3d_onboard::{clamp_to_box, ActiveSet, Bounds, ExactFilter, QpData, QpError};

use crate::config::{FilterConfig, Solver};
use crate::polish::Polish;

/// Why the filter used the closed-form fallback instead of the QP answer.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum FallbackReason {
    /// Clarabel ended with a status other than `Solved` / `AlmostSolved`.
    Status(SolverStatus),
    /// The solver reported success but the answer (after clamping to the
    /// box) failed the hard-decrease check or was not finite, or the scaled
    /// problem had a non-finite entry.
    Verification,
    /// Clarabel refused the data update (should not happen: presolve,
    /// zero-dropping and chordal decomposition are off).
    DataUpdate,
    /// `d*(Theta) = 0`: no admissible input decreases `V` (only at
    /// `Theta = 0` for valid bounds; the clipped nominal input is returned).
    NoDecreaseAvailable,
    /// The exact solver certified no optimum ([`QpError`]).
    Exact(QpError),
}

/// Which solver produced a QP answer.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum QpAnswer {
    /// The exact solver of nh3d-onboard (KKT-certified).
    Exact,
    /// Clarabel, with its status `Solved` or `AlmostSolved` (polished when
    /// [`SafetyFilter::last_qp`] says so).
    Clarabel(SolverStatus),
}

/// Which code path produced the input.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum FilterPath {
    /// The nominal input met every constraint; returned bit-for-bit, no solver
    /// was called (with the hold check, times [`Filtered::hold_scale`]).
    Passthrough,
    /// The QP answer.
    Qp(QpAnswer),
    /// The closed-form fallback: within the bounds and meeting the hard decrease.
    Fallback(FallbackReason),
}

/// Result of one filter step: nh3d-onboard's record with this crate's
/// [`FilterPath`] (which also names Clarabel's answers). Its `hold_scale` is
/// the factor of the hold check ([`FilterConfig::with_hold`]).
pub type Filtered = nh3d_onboard::Filtered<FilterPath>;

/// Why a filter step failed.
#[derive(Clone, Debug, PartialEq)]
pub enum FilterError {
    /// The generated law refused the state or the gains, or an output was
    /// not finite (for example `a_v` at `rho = 0`, outside D).
    Law(LawError),
    /// A nominal input passed to [`SafetyFilter::filter_nominal`] is not finite.
    NonFiniteNominal,
    /// Clarabel refused to build the solver (message from Clarabel).
    SolverSetup(String),
}

impl fmt::Display for FilterError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            FilterError::Law(e) => write!(f, "law: {e}"),
            FilterError::NonFiniteNominal => write!(f, "nominal input is not finite"),
            FilterError::SolverSetup(m) => write!(f, "clarabel setup failed: {m}"),
        }
    }
}

impl std::error::Error for FilterError {}

impl From<LawError> for FilterError {
    fn from(e: LawError) -> Self {
        FilterError::Law(e)
    }
}

impl From<nh3d_onboard::FilterError> for FilterError {
    fn from(e: nh3d_onboard::FilterError) -> Self {
        match e {
            nh3d_onboard::FilterError::Law(l) => FilterError::Law(l),
            nh3d_onboard::FilterError::NonFiniteNominal => FilterError::NonFiniteNominal,
        }
    }
}

/// Interior-point statistics of the last Clarabel solve.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct QpStats {
    /// Clarabel iterations.
    pub iterations: u32,
    /// Whether the polish step ([`Polish::polish`]) produced the answer.
    pub polished: bool,
    /// Clarabel's own answer `[v, q, r~]` (before polishing, clamped to the
    /// box), kept so that tests can compare both with an exact solver.
    pub ipm_u: [f64; 3],
}

/// What [`Solver::CrossCheck`] recorded so far.
///
/// The disagreement of one QP is `max_i |u_exact_i - u_clarabel_i| /
/// (hi_i - lo_i)` (a NaN counts as infinite). It is split by where Clarabel's
/// answer came from, because the two populations mean different things:
/// - polished: Clarabel took the QP path and [`Polish::polish`] returned a
///   point that passed its KKT test, so both answers claim to be the unique
///   optimum of the same strictly convex QP; anything above rounding here is
///   a bug in one of them.
/// - unpolished: Clarabel took the QP path with its own interior-point
///   answer (the polish certified nothing). That answer is only within
///   [`IPM_TOL`] of the optimum in objective, which on near-LP instances is
///   up to half the box along a flat edge. When the exact solver answered on
///   the QP path its answer is KKT-certified ([`Filtered::certificate`]), so
///   such a disagreement is Clarabel's error.
///
/// QPs where one solver fell back and the other did not are counted in
/// `path_mismatches`; their disagreement enters only `max_disagreement`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct CrossCheck {
    /// QPs solved by both solvers.
    pub qps: u64,
    /// Largest disagreement over all of them (0 when both agreed bit for
    /// bit): the maximum of the two buckets below and of the path mismatches.
    pub max_disagreement: f64,
    /// Largest disagreement where Clarabel's answer was polished.
    pub max_disagreement_polished: f64,
    /// QPs where Clarabel took the QP path unpolished.
    pub unpolished: u64,
    /// Largest disagreement over those.
    pub max_disagreement_unpolished: f64,
    /// QPs where one solver answered and the other fell back.
    pub path_mismatches: u64,
}

/// `max_i |u_i - v_i| / (hi_i - lo_i)`, the cross-check's measure of one QP
/// ([`CrossCheck`]); NaN-safe: a NaN difference is the largest disagreement
/// there is (infinite).
#[must_use]
pub fn box_disagreement(data: &QpData, u: [f64; 3], v: [f64; 3]) -> f64 {
    let mut d = 0.0f64;
    for i in 0..3 {
        let di = (u[i] - v[i]).abs() / (data.hi[i] - data.lo[i]);
        // `f64::max` drops a NaN operand, so test each term.
        if di.is_nan() {
            return f64::INFINITY;
        }
        d = d.max(di);
    }
    d
}

const N_VAR: usize = 4;

/// Clarabel's stopping tolerances (gap and feasibility). Looser than
/// Clarabel's default 1e-8: the interior point only has to identify the
/// active set; [`Polish::polish`] then solves the QP exactly on it.
/// Measured (`tests/oracle.rs`): the same 10,000 of 10,000 answers polished
/// at 1e-8 and 1e-6, one iteration fewer at the median.
pub const IPM_TOL: f64 = 1e-7;

fn settings(max_iter: u32) -> DefaultSettings<f64> {
    // Iterative refinement is off for the same reason (the answer is polished);
    // on this 4-variable problem it costs about a third of the solve time.
    DefaultSettingsBuilder::default()
        .verbose(false)
        .presolve_enable(false)
        .input_sparse_dropzeros(false)
        .equilibrate_enable(false)
        .iterative_refinement_enable(false)
        .tol_gap_abs(IPM_TOL)
        .tol_gap_rel(IPM_TOL)
        .tol_feas(IPM_TOL)
        .max_iter(max_iter)
        .build()
        .unwrap_or_default()
}

/// Clarabel and its data buffers, built once and updated in place.
struct ClarabelQp {
    solver: DefaultSolver<f64>,
    q_buf: Vec<f64>,
    p_buf: Vec<f64>,
    a_buf: Vec<f64>,
    b_buf: Vec<f64>,
}

impl ClarabelQp {
    fn new(scale: [f64; 3], cfg: &FilterConfig) -> Result<ClarabelQp, FilterError> {
        let hw = cfg.h();
        let raw = [
            hw[0] * scale[0] * scale[0],
            hw[1] * scale[1] * scale[1],
            hw[2] * scale[2] * scale[2],
            cfg.slack_penalty(),
        ];
        let c = raw.iter().copied().fold(0.0, f64::max);
        let p_diag = [raw[0] / c, raw[1] / c, raw[2] / c, raw[3] / c];
        let p = CscMatrix::new(
            N_VAR,
            N_VAR,
            vec![0, 1, 2, 3, 4],
            vec![0, 1, 2, 3],
            p_diag.to_vec(),
        );
        // Rows: 0..6 the box (upper, lower per input), 6 the soft decay, 7 the
        // hard decrease. No `sigma' >= 0` row: it is implied at the optimum
        // (`nh3d_onboard::QpData::scaled`).
        let g = 1.0 / 3f64.sqrt();
        let a_buf = vec![1.0, -1.0, g, g, 1.0, -1.0, g, g, 1.0, -1.0, g, g, -1.0];
        let a = CscMatrix::new(
            N_ROWS,
            N_VAR,
            vec![0, 4, 8, 12, 13],
            vec![0, 1, 6, 7, 2, 3, 6, 7, 4, 5, 6, 7, 6],
            a_buf.clone(),
        );
        let q_buf = vec![0.0; N_VAR];
        let b_buf = vec![1.0, 0.0, 1.0, 1.0, 1.0, 1.0, 0.0, -0.1];
        let cones = [NonnegativeConeT(N_ROWS)];
        let solver = DefaultSolver::new(&p, &q_buf, &a, &b_buf, &cones, settings(cfg.max_iter()))
            .map_err(|e| FilterError::SolverSetup(format!("{e:?}")))?;
        Ok(ClarabelQp {
            solver,
            q_buf,
            p_buf: p_diag.to_vec(),
            a_buf,
            b_buf,
        })
    }
}

/// The CLF-QP safety filter: the on-board filter ([`ExactFilter`]) and,
/// for [`Solver::Clarabel`] / [`Solver::CrossCheck`], one Clarabel solver
/// built once in [`SafetyFilter::new`] and updated in place each step.
pub struct SafetyFilter {
    cfg: FilterConfig,
    exact: ExactFilter,
    /// The exact solver's warm start (the previous QP's active set).
    warm: ActiveSet,
    clarabel: Option<ClarabelQp>,
    solves: u64,
    last: QpStats,
    cross: CrossCheck,
}

impl fmt::Debug for SafetyFilter {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("SafetyFilter")
            .field("bounds", self.exact.bounds())
            .field("cfg", &self.cfg)
            .finish_non_exhaustive()
    }
}

impl SafetyFilter {
    /// Build the filter (and Clarabel, unless the solver is [`Solver::Exact`]).
    ///
    /// # Errors
    ///
    /// [`FilterError::SolverSetup`] if Clarabel refuses the initial problem.
    pub fn new(bounds: Bounds, cfg: FilterConfig) -> Result<SafetyFilter, FilterError> {
        let exact = ExactFilter::new(bounds, *cfg.onboard());
        let clarabel = match cfg.solver() {
            Solver::Exact => None,
            Solver::Clarabel | Solver::CrossCheck => Some(ClarabelQp::new(exact.scale(), &cfg)?),
        };
        Ok(SafetyFilter {
            cfg,
            exact,
            warm: ActiveSet::EMPTY,
            clarabel,
            solves: 0,
            last: QpStats::default(),
            cross: CrossCheck::default(),
        })
    }

    /// The bounds.
    #[must_use]
    pub fn bounds(&self) -> &Bounds {
        self.exact.bounds()
    }

    /// The on-board filter this one runs ([`Solver::Exact`]) or checks.
    #[must_use]
    pub fn exact(&self) -> &ExactFilter {
        &self.exact
    }

    /// The box the filter enforces at range `rho`
    /// ([`ExactFilter::effective_bounds`]).
    #[must_use]
    pub fn effective_bounds(&self, rho: f64) -> Bounds {
        self.exact.effective_bounds(rho)
    }

    /// Statistics of the last Clarabel solve (iterations, polished or not).
    #[must_use]
    pub fn last_qp(&self) -> QpStats {
        self.last
    }

    /// What [`Solver::CrossCheck`] has recorded so far (zeros otherwise).
    #[must_use]
    pub fn cross_check(&self) -> CrossCheck {
        self.cross
    }

    /// Run Clarabel again on the QP it solved last (its data are still
    /// loaded; no update, no polish) and return the status and iterations.
    /// A diagnostic for benchmarks: the solver's own share of a QP step
    /// (`qp_bench`). Clarabel does not warm-start, so this is a full solve.
    /// Counted in [`SafetyFilter::qp_solves`]. `(Unsolved, 0)` without
    /// Clarabel ([`Solver::Exact`]).
    pub fn resolve_last_qp(&mut self) -> (SolverStatus, u32) {
        let Some(c) = self.clarabel.as_mut() else {
            return (SolverStatus::Unsolved, 0);
        };
        self.solves += 1;
        c.solver.solve();
        (c.solver.solution.status, c.solver.solution.iterations)
    }

    /// How many QPs this filter has solved (Clarabel's `solve` calls, or the
    /// exact solver's solves with [`Solver::Exact`]; both with cross-check).
    #[must_use]
    pub fn qp_solves(&self) -> u64 {
        self.solves
    }

    /// The configuration.
    #[must_use]
    pub fn config(&self) -> &FilterConfig {
        &self.cfg
    }

    /// The QP data at `state` for the nominal input `u_nom`.
    ///
    /// # Errors
    ///
    /// [`FilterError::Law`] if the generated `filter_terms` refuses the
    /// state (including `rho = 0`, where `a_v` is not finite).
    pub fn qp_data(
        &self,
        state: &Spherical,
        gains: &Gains,
        u_nom: [f64; 3],
    ) -> Result<QpData, FilterError> {
        Ok(self.exact.qp_data(state, gains, u_nom)?)
    }

    /// Filter the paper's nominal law (Theorem 1) at `state`. The law, `V`
    /// and the input row come from one generated call
    /// (`nh3d_generated::law_and_filter_terms`).
    ///
    /// # Errors
    ///
    /// [`FilterError::Law`] for a state outside D (including `rho = 0` and
    /// non-finite fields), bad gains, or a non-finite law output.
    pub fn filter(&mut self, state: &Spherical, gains: &Gains) -> Result<Filtered, FilterError> {
        let t = nh3d_generated::law_and_filter_terms(state, gains)?;
        let n = t.inputs;
        let data = QpData::from_cos(
            [n.v, n.q, n.r_tilde],
            t.input_row,
            t.lyapunov,
            &self.exact.effective_bounds(state.rho),
            t.cos_theta,
        );
        Ok(self.filter_data(state, gains, &data))
    }

    /// Filter an arbitrary finite nominal input `u_nom = [v, q, r~]`.
    ///
    /// # Errors
    ///
    /// As [`SafetyFilter::filter`]; [`FilterError::NonFiniteNominal`].
    pub fn filter_nominal(
        &mut self,
        state: &Spherical,
        gains: &Gains,
        u_nom: [f64; 3],
    ) -> Result<Filtered, FilterError> {
        if !u_nom.iter().all(|x| x.is_finite()) {
            return Err(FilterError::NonFiniteNominal);
        }
        let data = self.qp_data(state, gains, u_nom)?;
        Ok(self.filter_data(state, gains, &data))
    }

    /// The filter proper on the problem data at `state`, then the hold check.
    fn filter_data(&mut self, state: &Spherical, gains: &Gains, data: &QpData) -> Filtered {
        let out = match self.cfg.solver() {
            Solver::Exact => self.instant_exact(data),
            Solver::Clarabel => self.instant_clarabel(data),
            Solver::CrossCheck => {
                let c = self.instant_clarabel(data);
                if matches!(c.path, FilterPath::Qp(_) | FilterPath::Fallback(_)) {
                    let e = self.instant_exact(data);
                    self.record_cross(data, &c, &e);
                }
                c
            }
        };
        self.exact.held(state, gains, data, out)
    }

    /// Record one cross-checked QP: `c` is Clarabel's answer (its polish
    /// flag in `self.last`, set by this step's solve when `c` took the QP
    /// path), `e` the exact solver's.
    fn record_cross(&mut self, data: &QpData, c: &Filtered, e: &Filtered) {
        let d = box_disagreement(data, c.u, e.u);
        let x = &mut self.cross;
        x.qps += 1;
        let c_qp = matches!(c.path, FilterPath::Qp(_));
        let e_qp = matches!(e.path, FilterPath::Qp(_));
        if c_qp != e_qp {
            x.path_mismatches += 1;
        } else if c_qp && self.last.polished {
            x.max_disagreement_polished = x.max_disagreement_polished.max(d);
        } else if c_qp {
            x.unpolished += 1;
            x.max_disagreement_unpolished = x.max_disagreement_unpolished.max(d);
        }
        x.max_disagreement = x.max_disagreement.max(d);
    }

    /// The exact filter at the sample instant (nh3d-onboard's own path).
    fn instant_exact(&mut self, data: &QpData) -> Filtered {
        let o = self.exact.filter_instant(data, &mut self.warm);
        if o.kkt_solves > 0 {
            self.solves += 1;
        }
        o.map_path(|p| match p {
            nh3d_onboard::FilterPath::Passthrough => FilterPath::Passthrough,
            nh3d_onboard::FilterPath::Qp => FilterPath::Qp(QpAnswer::Exact),
            nh3d_onboard::FilterPath::Fallback(r) => FilterPath::Fallback(match r {
                nh3d_onboard::FallbackReason::Solver(e) => FallbackReason::Exact(e),
                nh3d_onboard::FallbackReason::Verification => FallbackReason::Verification,
                nh3d_onboard::FallbackReason::NoDecreaseAvailable => {
                    FallbackReason::NoDecreaseAvailable
                }
            }),
        })
    }

    fn instant_clarabel(&mut self, data: &QpData) -> Filtered {
        let u_nom = data.u_nom;
        if data.admits(u_nom, self.exact.config()) {
            return self.finish(data, u_nom, FilterPath::Passthrough);
        }
        if data.d_star.is_nan() || data.d_star <= 0.0 {
            let u = clamp_to_box(u_nom, data.lo, data.hi);
            return self.finish(
                data,
                u,
                FilterPath::Fallback(FallbackReason::NoDecreaseAvailable),
            );
        }
        match self.solve_clarabel(data) {
            Ok((u, status)) => self.finish(data, u, FilterPath::Qp(QpAnswer::Clarabel(status))),
            Err(reason) => {
                let u = nh3d_onboard::fallback(data, self.exact.config());
                self.finish(data, u, FilterPath::Fallback(reason))
            }
        }
    }

    fn finish(&self, data: &QpData, u: [f64; 3], path: FilterPath) -> Filtered {
        self.exact.finish(data, u, path)
    }

    fn solve_clarabel(
        &mut self,
        data: &QpData,
    ) -> Result<([f64; 3], SolverStatus), FallbackReason> {
        let sp = data
            .scaled(self.exact.config(), self.exact.scale())
            .ok_or(FallbackReason::Verification)?;
        let Some(c) = self.clarabel.as_mut() else {
            return Err(FallbackReason::DataUpdate);
        };
        let qp = sp.qp;
        c.p_buf.copy_from_slice(&qp.p);
        c.q_buf.copy_from_slice(&qp.q);
        for i in 0..3 {
            c.a_buf[4 * i + 2] = qp.g[i];
            c.a_buf[4 * i + 3] = qp.g[i];
        }
        c.a_buf[12] = -1.0;
        c.b_buf.copy_from_slice(&qp.h);
        c.solver
            .update_P(&c.p_buf)
            .and_then(|()| c.solver.update_q(&c.q_buf))
            .and_then(|()| c.solver.update_A(&c.a_buf))
            .and_then(|()| c.solver.update_b(&c.b_buf))
            .map_err(|_| FallbackReason::DataUpdate)?;
        self.solves += 1;
        c.solver.solve();
        let sol = &c.solver.solution;
        let status = sol.status;
        if !matches!(status, SolverStatus::Solved | SolverStatus::AlmostSolved) {
            return Err(FallbackReason::Status(status));
        }
        let mut active = [false; N_ROWS];
        for i in 0..N_ROWS {
            active[i] = sol.z[i] > sol.s[i];
        }
        let polished = qp.polish(&active);
        let ipm_x = [sol.x[0], sol.x[1], sol.x[2], sol.x[3]];
        let x = polished.unwrap_or(ipm_x);
        let ipm_u = clamp_to_box(
            [ipm_x[0] * sp.t[0], ipm_x[1] * sp.t[1], ipm_x[2] * sp.t[2]],
            data.lo,
            data.hi,
        );
        self.last = QpStats {
            iterations: sol.iterations,
            polished: polished.is_some(),
            ipm_u,
        };
        let u = data
            .unscale(&sp, x, self.exact.config())
            .ok_or(FallbackReason::Verification)?;
        Ok((u, status))
    }
}
