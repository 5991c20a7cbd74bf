//! Prints what [`stc_trace::read_trace`] reads from a trace: whether it is truncated, and the
//! message count of every topic.
//!
//! ```text
//! cargo run -p stc-trace --example trace_info -- TRACE.mcap
//! ```

fn main() -> anyhow::Result<()> {
    let Some(path) = std::env::args().nth(1) else {
        anyhow::bail!("usage: trace_info TRACE.mcap");
    };
    let trace = stc_trace::read_trace(&path)?;
    println!("{path}: truncated {}", trace.truncated);
    if let Some(why) = &trace.truncation {
        println!("  streaming read stopped {why}");
    }
    if let Some(run) = &trace.run {
        println!(
            "  run {} (robot {}, scenario {}, trigger {}, clock {})",
            run.run_id, run.robot_id, run.scenario, run.trigger, run.clock
        );
    }
    for (topic, count) in &trace.message_counts {
        println!("  {topic:<24} {count:>8}");
    }
    println!(
        "  summary: {}",
        trace
            .summary
            .as_ref()
            .map_or("none".to_string(), |s| s.to_string())
    );
    Ok(())
}
