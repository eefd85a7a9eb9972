//! The falsification campaign: random scenarios, every one `swarm check` calls `guaranteed`
//! launched as real processes with several seeds, which must then converge with no safety and
//! no contract violation; small ones are also explored by `swarm verify`, which must agree.
//!
//! A scenario is drawn from a seeded Xoshiro256++ stream (`campaign seed`, scenario index):
//! quantizer (`a`, `M`, `ω`), shape (line, V, circle) and spacing, safe band, initial spreads
//! (random cells, or perturbed positions off the lattice), path (straight, log-polar),
//! schedule (sequential, parallel, async with or without `run.max_skew_ms`), capture delay,
//! speed and perception (exact, contract). Each of its seeds is a scenario file of its own
//! (the seed draws the initial state and the pairs), checked on its own.

use crate::{Sandbox, bin, run, summary};
use rand::{Rng, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use serde_json::Value;
use std::fmt::Write as _;
use std::time::Duration;

/// One drawn scenario, without its seed.
#[derive(Debug, Clone)]
pub struct Spec {
    /// Index in the campaign.
    pub index: usize,
    /// Followers.
    pub followers: usize,
    /// `formation.shape`.
    pub shape: &'static str,
    /// `motion.path`.
    pub path: &'static str,
    /// `run.schedule`.
    pub schedule: &'static str,
    /// `perception.model`.
    pub perception: &'static str,
    /// `perception.delay_ms`.
    pub delay_ms: f64,
    /// `run.max_skew_ms` (async only).
    pub max_skew_ms: Option<f64>,
    /// The scenario text after `seed = ...`.
    pub body: String,
}

impl Spec {
    /// The scenario file for `seed`.
    pub fn toml(&self, seed: u64) -> String {
        format!(
            "name = \"falsify-{}\"\nseed = {seed}\n{}",
            self.index, self.body
        )
    }
}

fn pick<T: Copy>(rng: &mut Xoshiro256PlusPlus, xs: &[T]) -> T {
    xs[rng.random_range(0..xs.len())]
}

/// Scenario `index` of the campaign seeded with `campaign`.
pub fn draw(campaign: u64, index: usize) -> Spec {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(
        campaign ^ (index as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15),
    );
    let followers = rng.random_range(2..=6usize);
    let a = pick(&mut rng, &[1.2, 1.25, 1.3, 1.4]);
    let m = pick(&mut rng, &[8u32, 12, 16, 24]);
    let omega = pick(&mut rng, &[0.55, 0.6, 0.65, 0.7]);
    let shape = pick(&mut rng, &["line", "v", "circle"]);
    let spacing: f64 = rng.random_range(3.0..8.0);
    // d_min close to the spacing sometimes: where chords and non-consecutive drones can
    // cut inside it.
    let d_min: f64 = spacing * rng.random_range(0.2..0.65);
    let d_max: f64 = spacing * rng.random_range(3.0..6.0);
    let path = pick(&mut rng, &["straight", "straight", "log-polar"]);
    let schedule = pick(&mut rng, &["sequential", "parallel", "async"]);
    let perception = pick(&mut rng, &["exact", "contract"]);
    let delay_ms = pick(&mut rng, &[0.0, 0.0, 2.0, 5.0, 10.0, 20.0]);
    let max_skew_ms = if schedule == "async" {
        pick(
            &mut rng,
            &[None, Some(1.0), Some(2.0), Some(5.0), Some(20.0)],
        )
    } else {
        None
    };
    let speed = if schedule == "async" {
        pick(&mut rng, &[10.0, 20.0, 40.0])
    } else {
        pick(&mut rng, &[1.0, 5.0, 20.0])
    };
    let extreme = shape == "line" && rng.random_bool(0.5);
    let initial = if extreme {
        // Index errors at the very edges of S_0 and of the angular window, summing to 0: the
        // cells closest to d_min, and the longest angular jumps, where straight chords cut in.
        let idx = |r: f64| (r.ln() / f64::ln(a)).round() as i64;
        let k = idx(spacing);
        let (lo, hi) = (idx(d_min) - k + 1, idx(d_max) - k - 1);
        let w = (m as i64 / 4 - 1).max(0);
        let zero_sum = |rng: &mut Xoshiro256PlusPlus, lo: i64, hi: i64| -> Vec<i64> {
            let mut z: Vec<i64> = (0..followers)
                .map(|_| if rng.random_bool(0.5) { lo } else { hi })
                .collect();
            let mut sum: i64 = z.iter().sum();
            let mut guard = 0;
            while sum != 0 && guard < 10_000 {
                let i = rng.random_range(0..followers);
                if sum > 0 && z[i] > lo {
                    z[i] -= 1;
                    sum -= 1;
                } else if sum < 0 && z[i] < hi {
                    z[i] += 1;
                    sum += 1;
                }
                guard += 1;
            }
            z
        };
        let (zr, za) = if rng.random_bool(0.5) {
            (
                zero_sum(&mut rng, lo.min(0), hi.max(0)),
                zero_sum(&mut rng, -w, w),
            )
        } else {
            // Neighbours at the lowest cells, turned as far apart as the window allows: the
            // issue's chord (z_r = (-3, -2, 5), z_θ = (-3, 3, 0)) is of this kind.
            let mut zr: Vec<i64> = (0..followers).map(|i| lo.min(0) + (i % 2) as i64).collect();
            let mut za: Vec<i64> = (0..followers)
                .map(|i| if i % 2 == 0 { -w } else { w })
                .collect();
            let (sr, sa): (i64, i64) = (
                zr[..followers - 1].iter().sum(),
                za[..followers - 1].iter().sum(),
            );
            zr[followers - 1] = -sr;
            za[followers - 1] = -sa;
            (zr, za)
        };
        format!("kind = \"explicit\"\nz_radial = {zr:?}\nz_angular = {za:?}\n")
    } else if rng.random_bool(0.2) {
        format!(
            "kind = \"perturbed\"\nsigma_m = {:.3}\n",
            rng.random_range(0.02..0.4)
        )
    } else {
        format!(
            "kind = \"random\"\nradial_spread = {}\nangular_spread = {}\n",
            // Radial draws are clamped to S_0, so a wide spread reaches its edges, where the
            // cells are closest to d_min; angular draws up to M/4 - 1 keep a window below M/2.
            rng.random_range(1..=6),
            rng.random_range(0..=(m as i64 / 4 - 1))
        )
    };
    let mut body = String::new();
    let _ = write!(
        body,
        "[swarm]\nfollowers = {followers}\nspeed_mps = {speed}\n\
         [quantizer]\nstep_radius = {a}\nsectors = {m}\nomega = {omega}\n\
         [safety]\nd_min = {d_min:.3}\nd_max = {d_max:.3}\n\
         [formation]\nshape = \"{shape}\"\nspacing_m = {spacing:.3}\n\
         [initial]\n{initial}\
         [perception]\nmodel = \"{perception}\"\ndelay_ms = {delay_ms}\n\
         [motion]\npath = \"{path}\"\n\
         [run]\nschedule = \"{schedule}\"\nmax_rounds = 20000\nround_timeout_ms = 20000\n"
    );
    if schedule == "async" {
        body.push_str("tick_hz = 8.0\n");
    }
    if let Some(s) = max_skew_ms {
        let _ = writeln!(body, "max_skew_ms = {s}");
    }
    Spec {
        index,
        followers,
        shape,
        path,
        schedule,
        perception,
        delay_ms,
        max_skew_ms,
        body,
    }
}

/// What one seeded scenario did.
#[derive(Debug, Clone)]
pub struct Trial {
    /// The scenario's index.
    pub index: usize,
    /// Its seed.
    pub seed: u64,
    /// `check`'s verdict: `guaranteed`, `not-guaranteed`, or `invalid` (refused as input).
    pub verdict: String,
    /// For a guaranteed one: the launch's outcome.
    pub outcome: Option<String>,
    /// For a guaranteed one: recorded rounds that left the safe set.
    pub safety_violations: u64,
    /// For a guaranteed one: estimates outside the contract.
    pub contract_violations: u64,
    /// For a guaranteed one with at most 4 followers: `verify`'s (safe, converges).
    pub verify: Option<(bool, bool)>,
    /// Why it counts as a false guarantee (empty when it does not).
    pub failure: Option<String>,
    /// The scenario text (kept for a failure's report).
    pub toml: String,
    /// The ids of the required checks that failed (why it is not guaranteed).
    pub failed_checks: Vec<String>,
}

impl Trial {
    /// Whether `check` said `guaranteed`.
    pub fn guaranteed(&self) -> bool {
        self.verdict == "guaranteed"
    }
}

/// Checks the seeded scenario and, when guaranteed, launches and (small) verifies it.
pub fn trial(spec: &Spec, seed: u64, watchdog: Duration) -> Trial {
    let sb = Sandbox::new(&format!("fz{}-{seed}", spec.index));
    let toml = spec.toml(seed);
    let path = sb.write("scenario.toml", &toml);
    let p = path.display().to_string();
    let mut t = Trial {
        index: spec.index,
        seed,
        verdict: String::new(),
        outcome: None,
        safety_violations: 0,
        contract_violations: 0,
        verify: None,
        failure: None,
        toml,
        failed_checks: Vec::new(),
    };
    let check = run(&bin("swarm"), &["check", "--json", &p], watchdog);
    match check.status.code() {
        Some(2) => {
            t.verdict = "invalid".into();
            return t;
        }
        Some(0 | 1) => {}
        other => {
            t.verdict = "error".into();
            t.failure = Some(format!("check exited {other:?}: {}", check.stderr));
            return t;
        }
    }
    let v: Value = match serde_json::from_str(&check.stdout) {
        Ok(v) => v,
        Err(e) => {
            t.verdict = "error".into();
            t.failure = Some(format!("check --json: {e}"));
            return t;
        }
    };
    t.verdict = v["verdict"].as_str().unwrap_or("?").to_owned();
    t.failed_checks = v["theorems"]
        .as_array()
        .map(|ts| {
            ts.iter()
                .filter(|c| c["required"] == true && c["holds"] == false)
                .filter_map(|c| c["id"].as_str().map(str::to_owned))
                .collect()
        })
        .unwrap_or_default();
    if !t.guaranteed() {
        return t;
    }
    let out = sb.out_dir();
    let l = run(
        &bin("swarm"),
        &[
            "launch",
            &p,
            "--out",
            &out.display().to_string(),
            "--run-id",
            sb.run_id(),
            "--quiet",
        ],
        watchdog,
    );
    let s = if out.join("summary.json").exists() {
        summary(&out)
    } else {
        Value::Null
    };
    t.outcome = s["outcome"].as_str().map(str::to_owned);
    t.safety_violations = s["monitors"]["safety_violations"].as_u64().unwrap_or(0);
    t.contract_violations = s["monitors"]["contract_violations"].as_u64().unwrap_or(0);
    let mut why = Vec::new();
    if t.outcome.as_deref() != Some("converged") {
        why.push(format!(
            "ended {:?} (exit {:?}): {}",
            t.outcome,
            l.status.code(),
            s["message"]
        ));
    }
    if t.safety_violations > 0 {
        why.push(format!(
            "{} rounds left the safe set (closest consecutive {}, closest any two {} between {})",
            t.safety_violations,
            s["monitors"]["worst_min_consecutive_m"],
            s["monitors"]["worst_min_any_m"],
            s["monitors"]["worst_pair"]
        ));
    }
    if t.contract_violations > 0 {
        why.push(format!("{} contract violations", t.contract_violations));
    }
    if l.status.code() != Some(0) {
        why.push(format!("launch exited {:?}", l.status.code()));
    }
    if spec.followers <= 4 {
        let vr = run(&bin("swarm"), &["verify", "--json", &p], watchdog);
        match serde_json::from_str::<Value>(&vr.stdout) {
            Ok(v) => {
                let safe = v["safe"] == Value::Bool(true);
                let conv = v["converges"] == Value::Bool(true);
                t.verify = Some((safe, conv));
                if !(safe && conv) {
                    why.push(format!(
                        "verify disagrees: safe {safe}, converges {conv}: {}",
                        v["motion"]
                    ));
                }
            }
            // A state space beyond the verifier's limit is no disagreement.
            Err(_) if vr.stderr.contains("state space exceeds") => {}
            Err(e) => why.push(format!("verify --json: {e}: {}", vr.stderr)),
        }
    }
    if !why.is_empty() {
        t.failure = Some(why.join("; "));
    }
    t
}

/// The campaign's counts.
#[derive(Debug, Clone, Default)]
pub struct Tally {
    /// Scenarios drawn.
    pub scenarios: usize,
    /// Seeded scenario files checked.
    pub checked: usize,
    /// Refused as input.
    pub invalid: usize,
    /// Called `guaranteed` (and launched).
    pub guaranteed: usize,
    /// Of those, the ones that converged with no violation.
    pub held: usize,
    /// Guaranteed ones `verify` also explored.
    pub verified: usize,
    /// False guarantees.
    pub false_guaranteed: usize,
}

impl Tally {
    /// Counts `trials` of `scenarios` drawn scenarios.
    pub fn of(scenarios: usize, trials: &[Trial]) -> Self {
        let mut t = Tally {
            scenarios,
            checked: trials.len(),
            ..Tally::default()
        };
        for x in trials {
            t.invalid += usize::from(x.verdict == "invalid");
            t.guaranteed += usize::from(x.guaranteed());
            t.verified += usize::from(x.verify.is_some());
            t.false_guaranteed += usize::from(x.failure.is_some());
            t.held += usize::from(x.guaranteed() && x.failure.is_none());
        }
        t
    }

    /// The table the test and the benchmark print.
    pub fn table(&self) -> String {
        format!(
            "| scenarios | seeded files checked | invalid | guaranteed (launched) | converged, safe, contract kept | verified too | false guaranteed |\n\
             |---|---|---|---|---|---|---|\n\
             | {} | {} | {} | {} | {} | {} | {} |\n",
            self.scenarios,
            self.checked,
            self.invalid,
            self.guaranteed,
            self.held,
            self.verified,
            self.false_guaranteed
        )
    }
}

/// Runs `scenarios` drawn scenarios × `seeds` seeds on `jobs` threads.
pub fn campaign(
    campaign_seed: u64,
    scenarios: usize,
    seeds: &[u64],
    jobs: usize,
    watchdog: Duration,
    progress: &(dyn Fn(&Trial) + Sync),
) -> Vec<Trial> {
    let work: Vec<(Spec, u64)> = (0..scenarios)
        .flat_map(|i| {
            let s = draw(campaign_seed, i);
            seeds.iter().map(move |&seed| (s.clone(), seed))
        })
        .collect();
    let next = std::sync::atomic::AtomicUsize::new(0);
    let out = std::sync::Mutex::new(Vec::new());
    std::thread::scope(|scope| {
        for _ in 0..jobs.max(1) {
            scope.spawn(|| {
                loop {
                    let k = next.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
                    let Some((spec, seed)) = work.get(k) else {
                        break;
                    };
                    let t = trial(spec, *seed, watchdog);
                    progress(&t);
                    out.lock().unwrap_or_else(|e| e.into_inner()).push(t);
                }
            });
        }
    });
    let mut v = out.into_inner().unwrap_or_else(|e| e.into_inner());
    v.sort_by_key(|t| (t.index, t.seed));
    v
}
