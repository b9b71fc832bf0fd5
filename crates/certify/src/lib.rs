#![doc = include_str!("../README.md")]
#![forbid(unsafe_code)]

mod config;
mod report;
mod run;
mod sampling;

pub use config::{CertifyError, Config};
pub use report::{verdict, write_report, FIGURE_FILES};
pub use run::{
    metric_d, rate_c, run, run_sample, Envelope, Failure, SampleRecord, StratumStats, Summary,
    Timing, ToleranceStudy, Violation, ViolationKind,
};
pub use sampling::{
    draw_sample, stratum_counts, stratum_of, Sample, Stratum, SAMPLING_DESIGN, SHELL_TANS, STRATA,
};
