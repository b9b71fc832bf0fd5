#![doc = include_str!("../README.md")]
#![forbid(unsafe_code)]

mod config;
mod report;
mod run;
mod sampling;
mod shard;
mod terminal;
mod variant;

pub use config::{CertifyError, Config, SensingConfig, DEFAULT_CONTROL_RATE};
/// Re-exported input box and filter configuration of nh3d-saturate.
pub use nh3d_saturate::{Bounds, BoundsError, FilterConfig};
pub use report::{
    verdict, write_report, write_report_with_figures, write_report_with_sections, HtmlSection,
    LinkedFigure, FIGURE_FILES,
};
pub use run::{
    bounded_horizon, ges_applies, merge, metric_d, rate_c, read_partials, run, run_sample,
    run_sample_variant, run_shard, run_variant, Certification, CheckOutcome, Envelope, Failure,
    FailureReason, FineRun, IntegrationCost, MergeError, Partial, SampleRecord, ShardTiming,
    StratumStats, Summary, Timing, ToleranceStudy, Violation, ViolationKind, HORIZON_PER_RANGE,
    PARTIAL_FORMAT, PARTIAL_VERSION, V_CONVERGED, V_MONO_TOL,
};
pub use sampling::{
    draw_sample, stratum_counts, stratum_of, Sample, Stratum, SAMPLING_DESIGN, SHELL_TANS, STRATA,
};
pub use shard::{Shard, ShardError};
pub use terminal::{Terminal, TerminalError, TerminalRegion, TerminalStatus};
pub use variant::{
    ControlError, Controller, NominalField, PathCounts, Variant, VariantInfo, DEFAULT_HARD_BETA,
    DEFAULT_RANGE_RATE, INPUT_TOL,
};
