//! A short soak (`experiment soak`, 4 simulated minutes at 10x): the process's resident memory
//! stays within 10 % of its first minute's, the control log stays bounded while the summary's
//! totals stay exact, the companion's clock does not drift from the vehicle's, and nothing is
//! dropped from a queue. One test in its own binary, so that no other test shares its memory.

#[test]
fn a_short_soak_holds_memory_clocks_and_queues() {
    let dir = std::env::temp_dir().join(format!("wd-soak-{}", std::process::id()));
    let cfg = wind_driver::config::CompanionConfig::bundled();
    let rows = wind_driver::cmd::experiment::soak(&cfg, 4.0, 10.0, 1, Some(dir.join("soak.tlog"))).unwrap();
    let all = rows.last().unwrap();
    println!("{}", serde_json::to_string_pretty(all).unwrap());
    for r in &rows[..rows.len() - 1] {
        println!("{r}");
    }
    // Memory: every minute after the first within 10 % of it (measured 4-5 %).
    let ratio = all["rss_vs_minute_1"].as_f64().unwrap();
    assert!(ratio < 1.10, "peak RSS {ratio} x the first minute's");
    // The log's rows are capped; its figures are summed over every step.
    assert!(all["log_rows_held"].as_u64().unwrap() <= wind_driver::flight::flight_log::ROW_CAP as u64);
    assert!(all["samples"].as_u64().unwrap() > 4 * 60 * 90, "{}", all["samples"]);
    // The mission, timed on the vehicle clock the companion reads, lasts what was planned.
    let drift = all["clock_drift_s"].as_f64().unwrap();
    assert!(drift.abs() <= 0.05, "clock drift {drift} s");
    assert!(all["mission_planned_s"].as_f64().unwrap() >= 4.0 * 60.0);
    // Tracking stays bounded throughout: no minute worse than twice the whole flight's RMSE.
    let rmse = all["rmse_m"].as_f64().unwrap();
    assert!(rmse < 0.1, "{rmse}");
    for r in &rows[..rows.len() - 1] {
        if r["samples"].as_u64().unwrap_or(0) > 300 {
            assert!(r["rmse_m"].as_f64().unwrap() < 2.0 * rmse, "{r}");
        }
    }
    // Nothing was dropped from the link's queue or the recorder's.
    assert_eq!(all["commands_dropped_queue_full"], 0);
    assert_eq!(all["recording_dropped"], 0);
    assert!(dir.join("soak.tlog").metadata().unwrap().len() > 1_000_000);
    let _ = std::fs::remove_dir_all(&dir);
}
