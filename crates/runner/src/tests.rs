use super::*;

const PAPER_GAINS: Gains = Gains {
    k1: 0.6,
    k2: 0.5,
    k3: 0.25,
    k4: 1.0,
    k5: 0.5,
};

fn spec(start: [f64; 5], t_end: f64) -> Spec {
    Spec {
        plant: Plant::Spherical,
        timing: Timing::Continuous,
        gains: PAPER_GAINS,
        start: Spherical::from_array(start),
        t_end,
        dt_out: 0.01,
        policy: Policy::default(),
    }
}

fn final_v(run: &Run<LawError>) -> f64 {
    let x = run.last().expect("a sample").x;
    lyapunov(&Spherical::from_array(x), &PAPER_GAINS).unwrap()
}

/// The nominal law that fails once `t` passes `fail_after` (counted by
/// field evaluations: fails from the `n`-th on).
struct FailsAfter {
    calls: u64,
    n: u64,
}

impl Control for FailsAfter {
    type Error = LawError;
    fn input(&mut self, s: &Spherical, g: &Gains) -> Result<[f64; 3], LawError> {
        NominalLaw.input(s, g)
    }
    fn field(&mut self, s: &Spherical, g: &Gains) -> Result<[f64; 5], LawError> {
        self.calls += 1;
        if self.calls >= self.n {
            return Err(LawError::NonFinite { field: "test" });
        }
        NominalLaw.field(s, g)
    }
    fn is_smooth(&self) -> bool {
        true
    }
    fn rejects_stage(_: &LawError) -> bool {
        false
    }
}

#[test]
fn decay_rate_is_the_smallest_of_the_five() {
    assert_eq!(PAPER_GAINS.decay_rate(), 0.15);
    let g = Gains {
        k4: 0.1,
        ..PAPER_GAINS
    };
    assert_eq!(g.decay_rate(), 0.1);
    assert_ne!(g.decay_rate(), PAPER_GAINS.decay_rate());
}

#[test]
fn one_method_choice() {
    assert_eq!(Policy::method(Timing::Continuous, true), Method::AutoRadau5);
    assert_eq!(Policy::method(Timing::Continuous, false), Method::Dopri5);
    assert_eq!(Policy::method(Timing::sampled(100.0), true), Method::Dopri5);
    let o = Policy::default().options(Timing::sampled(100.0), true, 2.0);
    assert_eq!(o.max_steps, DEFAULT_MAX_STEPS + 400);
    assert_eq!(o.atol, 1e-9 * 1e-3);
}

#[test]
fn an_oversized_output_grid_is_refused_before_any_work() {
    let mut ctl = FailsAfter {
        calls: 0,
        n: u64::MAX,
    };
    let s = Spec {
        t_end: 1.0,
        dt_out: 1e-7,
        ..spec([1.0, 0.1, 0.1, 0.1, 0.1], 1.0)
    };
    let err = run(&s, &mut ctl, Watch::default()).unwrap_err();
    assert!(
        matches!(
            err,
            SetupError::OutputBudget {
                max_rows: MAX_OUTPUT_ROWS,
                ..
            }
        ),
        "{err}"
    );
    assert!(err.to_string().contains("budget"));
    assert_eq!(ctl.calls, 0, "no field evaluation before the refusal");
    // Just inside the budget it runs.
    let ok = Spec {
        t_end: 1.0,
        dt_out: 1e-5,
        ..s
    };
    assert!(run(&ok, &mut NominalLaw, Watch::default()).is_ok());
}

/// The near-singular start of issue 13 on which plain DOPRI5 ran out of steps
/// at t = 1.7e-5: the one policy (Method::AutoRadau5) draws it to V <= 1e-6.
#[test]
fn the_near_singular_start_converges_under_the_policy() {
    let s = spec(
        [
            0.10170815275717701,
            -0.9794894540134695,
            2.723180380148138,
            -1.5697963271282298,
            2.220457243570726,
        ],
        60.0,
    );
    let r = run(&s, &mut NominalLaw, Watch::default()).unwrap();
    assert!(r.outcome.is_ok(), "{:?}", r.outcome);
    assert!(final_v(&r) <= 1e-6, "V = {}", final_v(&r));
    assert!(r.stats.jacobian_evals > 0, "Radau5 took over");
    // What the old choice did: DOPRI5 on the same loop fails.
    let old = Options {
        method: Method::Dopri5,
        ..s.policy.options(Timing::Continuous, true, s.t_end)
    };
    let res = nh3d_sim::solve(
        |_t, y: &[f64; 5]| closed_loop_field(&Spherical::from_array(*y), &PAPER_GAINS),
        s.start.to_array(),
        Grid::new(0.0, 20.0, 0.01).unwrap(),
        &old,
        &mut [],
    );
    assert!(matches!(res, Err(SimError::TooManySteps { .. })), "{res:?}");
}

#[test]
fn a_failed_run_keeps_its_samples_and_counters() {
    let mut ctl = FailsAfter { calls: 0, n: 300 };
    let r = run(
        &spec([1.0, 0.3, 0.2, 0.1, 0.1], 30.0),
        &mut ctl,
        Watch::default(),
    )
    .unwrap();
    assert!(
        matches!(r.outcome, Err(SimError::Field { .. })),
        "{:?}",
        r.outcome
    );
    assert!(r.samples.len() > 10, "kept {} samples", r.samples.len());
    let t_last = r.last().unwrap().t;
    assert!(t_last > 0.0 && t_last < 30.0);
    assert!(r.stats.field_evals >= 299 && r.stats.accepted_steps > 0);
}

#[test]
fn the_evaluation_budget_stops_the_run() {
    let s = Spec {
        policy: Policy {
            max_field_evals: Some(500),
            ..Policy::default()
        },
        ..spec([1.0, 0.3, 0.2, 0.1, 0.1], 30.0)
    };
    let r = run(&s, &mut NominalLaw, Watch::default()).unwrap();
    match r.outcome {
        Ok(End::Budget { t, field_evals }) => {
            assert!(
                t < 30.0 && field_evals > 500 && field_evals < 600,
                "{t} {field_evals}"
            );
        }
        other => panic!("{other:?}"),
    }
    // Without the budget the same run reaches the horizon.
    let r = run(
        &spec([1.0, 0.3, 0.2, 0.1, 0.1], 30.0),
        &mut NominalLaw,
        Watch::default(),
    )
    .unwrap();
    assert_eq!(r.outcome.unwrap(), End::Horizon);
}

#[test]
fn stop_barrier_settle_and_progress_events() {
    let seen = Cell::new(0.0f64);
    let progress = |t: f64| seen.set(t);
    let w = Watch {
        settle: Some(Level::Relative {
            v0: 1.0,
            ratio: 0.5,
        }),
        stop: Some(Level::Absolute(1e-6)),
        barrier_cos: Some(1e-9),
        progress: Some(&progress),
        ..Watch::default()
    };
    let s = spec([1.0, 0.3, 0.2, 0.1, 0.1], 200.0);
    let v0 = lyapunov(&s.start, &PAPER_GAINS).unwrap();
    let w = Watch {
        settle: Some(Level::Relative { v0, ratio: 0.5 }),
        ..w
    };
    let r = run(&s, &mut NominalLaw, w).unwrap();
    let Ok(End::Stopped { t }) = r.outcome else {
        panic!("{:?}", r.outcome)
    };
    assert!((final_v(&r) - 1e-6).abs() < 1e-9);
    assert_eq!(seen.get(), t.max(seen.get()));
    assert!(seen.get() > 0.0);
    let ts = r.settle.unwrap();
    assert!(ts > 0.0 && ts < t);
}

#[test]
fn the_cartesian_plant_follows_the_spherical_one() {
    let start = [1.0, 0.3, 0.2, 0.1, 0.1];
    let sph = run(&spec(start, 10.0), &mut NominalLaw, Watch::default()).unwrap();
    let cart_spec = Spec {
        plant: Plant::Cartesian,
        ..spec(start, 10.0)
    };
    let cart = run(&cart_spec, &mut NominalLaw, Watch::default()).unwrap();
    let xs = cartesian_of(&Spherical::from_array(sph.last().unwrap().x)).unwrap();
    let xc = cart.last().unwrap().x;
    for k in 0..5 {
        assert!((xs[k] - xc[k]).abs() < 1e-6, "{k}: {xs:?} {xc:?}");
    }
    // Sampled at 1 kHz the loop stays close too, and keeps every dt_out.
    let zoh = Spec {
        timing: Timing::sampled(1000.0),
        ..cart_spec
    };
    let z = run(&zoh, &mut NominalLaw, Watch::default()).unwrap();
    assert_eq!(z.samples.len(), 1001);
    assert!(z.samples.iter().all(|s| s.u.is_some()));
    let xz = z.last().unwrap().x;
    assert!((xz[0] - xc[0]).abs() < 1e-2, "{xz:?} {xc:?}");
}

/// The nominal law that records what it was shown and what it commanded.
#[derive(Default)]
struct Recorder {
    seen: Vec<Spherical>,
    commands: Vec<[f64; 3]>,
}

impl Control for Recorder {
    type Error = LawError;
    fn input(&mut self, s: &Spherical, g: &Gains) -> Result<[f64; 3], LawError> {
        let u = NominalLaw.input(s, g)?;
        self.seen.push(*s);
        self.commands.push(u);
        Ok(u)
    }
    fn field(&mut self, s: &Spherical, g: &Gains) -> Result<[f64; 5], LawError> {
        NominalLaw.field(s, g)
    }
    fn is_smooth(&self) -> bool {
        true
    }
    fn rejects_stage(_: &LawError) -> bool {
        false
    }
}

/// A sensed run of the nominal law at 100 Hz over 2 s, keeping every
/// control instant.
fn sensed(plant: Plant, sensing: Sensing) -> (Run<LawError>, Recorder) {
    let s = Spec {
        plant,
        timing: Timing::Sampled(sensing),
        dt_out: 1.0 / sensing.rate,
        ..spec([1.0, 0.3, 0.2, 0.1, 0.1], 2.0)
    };
    let mut rec = Recorder::default();
    let run = run(&s, &mut rec, Watch::default()).unwrap();
    assert!(run.outcome.is_ok(), "{:?}", run.outcome);
    (run, rec)
}

const NOISY: Noise = Noise {
    pos: 1e-3,
    ang: 2e-3,
};

#[test]
fn the_noise_is_reproducible_from_its_seed() {
    let noisy = Sensing {
        noise: NOISY,
        seed: 7,
        ..Sensing::exact(100.0)
    };
    for plant in [Plant::Spherical, Plant::Cartesian] {
        let (a, _) = sensed(plant, noisy);
        let (b, _) = sensed(plant, noisy);
        assert_eq!(a.samples, b.samples, "{plant:?}: same seed, same run");
        let (c, _) = sensed(plant, noisy.with_seed(8));
        assert_ne!(a.samples, c.samples, "{plant:?}: another seed, another run");
        let (exact, _) = sensed(plant, Sensing::exact(100.0));
        assert_ne!(a.samples, exact.samples, "{plant:?}: the noise acts");
    }
}

#[test]
fn the_controller_sees_the_noise_and_the_plant_stays_true() {
    let noisy = Sensing {
        noise: NOISY,
        seed: 3,
        ..Sensing::exact(100.0)
    };
    for plant in [Plant::Spherical, Plant::Cartesian] {
        let (run, rec) = sensed(plant, noisy);
        let mut view = View::new(plant, &spec([1.0, 0.3, 0.2, 0.1, 0.1], 2.0).start);
        // At each control instant the measured pitch differs from the true
        // one by a draw of N(0, sigma_ang): its spread is sigma_ang.
        let errors: Vec<f64> = run
            .samples
            .iter()
            .zip(&rec.seen)
            .map(|(smp, seen)| seen.theta - view.spherical(&smp.x).unwrap().theta)
            .collect();
        assert_eq!(errors.len(), 201);
        #[allow(clippy::cast_precision_loss)]
        let rms = (errors.iter().map(|e| e * e).sum::<f64>() / errors.len() as f64).sqrt();
        assert!(
            (0.8 * NOISY.ang..1.25 * NOISY.ang).contains(&rms),
            "{plant:?}: rms pitch error {rms}"
        );
        // Exact sensing shows the controller the true state.
        let (run, rec) = sensed(plant, Sensing::exact(100.0));
        let mut view = View::new(plant, &spec([1.0, 0.3, 0.2, 0.1, 0.1], 2.0).start);
        for (smp, seen) in run.samples.iter().zip(&rec.seen) {
            let truth = view.spherical(&smp.x).unwrap();
            assert!((seen.theta - truth.theta).abs() < 1e-12);
        }
    }
}

#[test]
fn each_command_acts_delay_periods_later() {
    for delay in [0usize, 1, 3] {
        let (run, rec) = sensed(
            Plant::Cartesian,
            Sensing {
                delay,
                ..Sensing::exact(100.0)
            },
        );
        for (k, smp) in run.samples.iter().take(rec.commands.len()).enumerate() {
            let want = if k < delay {
                [0.0; 3]
            } else {
                rec.commands[k - delay]
            };
            assert_eq!(smp.u, Some(want), "delay {delay}, instant {k}");
        }
    }
}

#[test]
fn bad_sensing_is_refused_before_any_work() {
    let bad = [
        (Sensing::exact(0.0), "rate"),
        (Sensing::exact(-5.0), "rate"),
        (Sensing::exact(f64::NAN), "rate"),
        (
            Sensing {
                noise: Noise {
                    pos: -1e-3,
                    ang: 0.0,
                },
                ..Sensing::exact(100.0)
            },
            "pos",
        ),
        (
            Sensing {
                noise: Noise {
                    pos: 0.0,
                    ang: f64::INFINITY,
                },
                ..Sensing::exact(100.0)
            },
            "ang",
        ),
        (
            Sensing {
                delay: 200,
                ..Sensing::exact(100.0)
            },
            "horizon",
        ),
    ];
    for (sensing, word) in bad {
        let s = Spec {
            plant: Plant::Cartesian,
            timing: Timing::Sampled(sensing),
            ..spec([1.0, 0.3, 0.2, 0.1, 0.1], 2.0)
        };
        let mut rec = Recorder::default();
        let err = run(&s, &mut rec, Watch::default()).unwrap_err();
        assert!(matches!(err, SetupError::Sensing(_)), "{err:?}");
        assert!(err.to_string().contains(word), "{err} should name {word}");
        assert!(rec.commands.is_empty(), "no work before the refusal");
    }
    // The longest delay that still acts is accepted.
    let ok = Sensing {
        delay: 199,
        ..Sensing::exact(100.0)
    };
    assert_eq!(ok.validate(2.0), Ok(()));
}
