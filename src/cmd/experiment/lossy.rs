//! `experiment lossy`: the default mission in R15 wind at 6 m/s (IWSO feed-forward, the default
//! configuration) through a relay that spoils the link as real radios do, in both directions:
//! random loss, jitter with reordering (a radio's, which keeps the order, and one drawn for each
//! datagram, which does not), duplicates, corrupted bytes, bursts of total loss. Flown in
//! real time (speed 1), since the link's delays and the companion's timeouts are wall-clock
//! seconds, on the exact state so that the link, not the estimator's noise, is what is measured.

use super::bar;
use crate::cmd::demo::{SimFlight, fly_simulated_through};
use crate::config::CompanionConfig;
use crate::flight::engage::AutopilotKind;
use serde_json::{Value, json};
use wind_testkit::relay::{DirectionCounts, Faults};

/// The cases: the clean link first.
pub fn cases() -> Vec<(&'static str, Faults)> {
    let f = Faults::default();
    vec![
        ("clean", f),
        ("20% loss", Faults { loss: 0.2, ..f }),
        (
            "0-50 ms jitter, 2% reordered",
            Faults {
                jitter_s: 0.05,
                reorder: 0.02,
                ..f
            },
        ),
        (
            "0-50 ms on each datagram (heavy reordering)",
            Faults {
                jitter_s: 0.05,
                jitter_each: true,
                ..f
            },
        ),
        ("2% duplicated", Faults { duplicate: 0.02, ..f }),
        (
            "1% bytes corrupted",
            Faults {
                corrupt_byte: 0.01,
                ..f
            },
        ),
        (
            "300 ms dead every 5 s",
            Faults {
                burst_every_s: 5.0,
                burst_s: 0.3,
                ..f
            },
        ),
    ]
}

fn counts(c: &DirectionCounts) -> Value {
    json!({
        "received": c.received,
        "dropped": c.dropped + c.burst_dropped,
        "duplicated": c.duplicated,
        "reordered": c.reordered,
        "corrupted": c.corrupted,
    })
}

fn round(x: Option<f64>) -> Value {
    x.filter(|v| v.is_finite())
        .map_or(Value::Null, |v| json!(crate::cmd::round_sig(v, 3)))
}

/// One flight a case, personality and seed (1..=repeats); RMSE ratios to the clean link's
/// seed-1 flight for that personality. A seed's cases fly at once, each on its own relay and
/// ports (real time leaves the cores mostly idle, as in `tests/lossy_link.rs`): 42 flights take
/// six flights' time.
pub fn lossy(config: &CompanionConfig, autopilots: &[AutopilotKind], repeats: usize) -> Result<Vec<Value>, String> {
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .map_err(|e| e.to_string())?;
    let cases = cases();
    let b = bar(cases.len() * autopilots.len() * repeats, "lossy");
    let mut rows = Vec::new();
    for &autopilot in autopilots {
        let mut clean = f64::NAN;
        let mut flown = Vec::new();
        for seed in 1..=repeats as u64 {
            let batch: Vec<_> = cases
                .iter()
                .map(|&(name, faults)| {
                    let mut f = SimFlight::new(autopilot, "r15:6");
                    f.config = config.clone();
                    f.speed = 1.0;
                    f.seed = seed;
                    let b = b.clone();
                    rt.spawn(async move {
                        let r = fly_simulated_through(&f, faults, seed).await;
                        b.inc(1);
                        (name, seed, r)
                    })
                })
                .collect();
            for h in batch {
                flown.push(rt.block_on(h).map_err(|e| format!("lossy flight: {e}"))?);
            }
        }
        // Rows in the table's order: case, then seed.
        flown.sort_by_key(|(name, seed, _)| (cases.iter().position(|(n, _)| n == name), *seed));
        for (name, seed, r) in flown {
            let r = r?;
            let s = &r.flight.summary;
            let rmse = s.rmse_m.filter(|_| s.completed);
            if name == "clean" && seed == 1 {
                clean = rmse.unwrap_or(f64::NAN);
            }
            rows.push(json!({
                "case": name,
                "autopilot": crate::cmd::autopilot_name(autopilot),
                "seed": seed,
                "completed": s.completed && r.sim.crash.is_none(),
                "reason": s.reason,
                "rmse_m": round(rmse),
                "rmse_x_clean": round(rmse.map(|v| v / clean)),
                "max_error_m": round(s.max_error_m),
                "relay_to_companion": counts(&r.to_companion),
                "relay_to_vehicle": counts(&r.to_vehicle),
                "companion_saw": serde_json::to_value(s.link_quality).unwrap_or(Value::Null),
                "rejected": serde_json::to_value(s.rejected).unwrap_or(Value::Null),
            }));
        }
    }
    b.finish_and_clear();
    Ok(rows)
}

/// The figure: each case's RMSE against the clean link's, a curve a personality and seed.
pub fn figure(rows: &[Value]) -> crate::plots::Figure {
    use crate::plots::figure::{OURS, PAPER, SECOND};
    use crate::plots::{Curve, Figure, Legend, Mark, Plot};
    let names: Vec<&str> = cases().iter().map(|(n, _)| *n).collect();
    let mut curves = Vec::new();
    for (ap, colour) in [("px4", OURS), ("ardupilot", SECOND)] {
        let pts: Vec<(f64, f64)> = rows
            .iter()
            .filter(|r| r["autopilot"] == ap && r["seed"] == 1)
            .filter_map(|r| {
                let i = names.iter().position(|n| r["case"] == *n)?;
                Some(((i + 1) as f64, r["rmse_x_clean"].as_f64()?))
            })
            .collect();
        if !pts.is_empty() {
            curves.push(Curve::new(format!("{ap}, seed 1"), pts, colour, Mark::LineDots));
        }
    }
    curves.push(Curve::new(
        "2x: the target",
        vec![(1.0, 2.0), (names.len() as f64, 2.0)],
        PAPER,
        Mark::Dashed,
    ));
    let mut p = Plot::new("position RMSE against the clean link", "ratio to clean (-)", curves);
    p.include_zero = true;
    p.legend = Legend::UpperLeft;
    let numbered: Vec<String> = names
        .iter()
        .enumerate()
        .map(|(i, n)| format!("{} {n}", i + 1))
        .collect();
    Figure::new(
        "A bad link: the default mission in R15 wind at 6 m/s through a spoiling relay, both directions",
        "case",
        vec![p],
    )
    .note(format!(
        "Cases: {}. Real time, exact telemetry; a missing point is a flight that did not complete. The counts are in lossy.csv.",
        numbered.join(", ")
    ))
}
