#![doc = include_str!("../README.md")]
#![forbid(unsafe_code)]

mod config;
mod report;
mod run;
mod sampling;

pub use config::{CertifyError, Config};
pub use report::{
    register_fonts, verdict, write_report, write_report_with_figures, LinkedFigure, FIGURE_FILES,
};
pub use run::{
    metric_d, rate_c, rescaled_field, run, run_sample, Envelope, Failure, SampleRecord,
    StratumStats, Summary, Timing, ToleranceStudy, Violation, ViolationKind, SPEED_LIMIT,
};
pub use sampling::{
    draw_sample, stratum_counts, stratum_of, Sample, Stratum, SAMPLING_DESIGN, SHELL_TANS, STRATA,
};
