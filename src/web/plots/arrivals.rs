//! Arrivals and completions over time.

use plotters::prelude::*;

use super::draw::*;
// The pages' blue, not plotters' pure one.
use super::draw::BLUE;

/// The unit of the time axis: the largest of minutes, hours and days that
/// still gives a few ticks over `span_ms`.
pub(super) fn time_unit(span_ms: i128) -> (f64, &'static str) {
    const MINUTE: i128 = 60_000;
    if span_ms <= 2 * 60 * MINUTE {
        (MINUTE as f64, "minutes")
    } else if span_ms <= 72 * 60 * MINUTE {
        ((60 * MINUTE) as f64, "hours")
    } else {
        ((24 * 60 * MINUTE) as f64, "days")
    }
}

/// `ms` since the Unix epoch as "YYYY-MM-DD HH:MM" (UTC).
pub(super) fn utc(ms: i64) -> String {
    match time::OffsetDateTime::from_unix_timestamp_nanos(ms as i128 * 1_000_000) {
        Ok(t) => format!(
            "{:04}-{:02}-{:02} {:02}:{:02}",
            t.year(),
            u8::from(t.month()),
            t.day(),
            t.hour(),
            t.minute()
        ),
        Err(_) => format!("{ms} ms after the epoch"),
    }
}

/// Points of the cumulative count of `times` as a step line, `x` in `unit`
/// since `origin`, ending at `x_end`. Events closer than a 2000th of the
/// span are merged into one step (under half a pixel), so the path stays
/// small however many participants there are.
pub(super) fn steps(
    times: &[i64],
    origin: i64,
    span_ms: i128,
    unit: f64,
    x_end: f64,
) -> Vec<(f64, f64)> {
    let mut sorted = times.to_vec();
    sorted.sort_unstable();
    let at = |t: i64| (t as i128 - origin as i128) as f64 / unit;
    let bucket = |t: i64| (t as i128 - origin as i128) * 2000 / span_ms.max(1);
    let mut out = vec![(0.0, 0.0)];
    let mut count = 0usize;
    let mut i = 0;
    while i < sorted.len() {
        let b = bucket(sorted[i]);
        let x = at(sorted[i]);
        let mut j = i;
        while j < sorted.len() && bucket(sorted[j]) == b {
            j += 1;
        }
        out.push((x, count as f64));
        count += j - i;
        out.push((x, count as f64));
        i = j;
    }
    out.push((x_end, count as f64));
    out
}

/// Cumulative arrivals and completions (count) against time since the first
/// arrival, in minutes, hours or days as the span requires; the first
/// arrival's UTC time is in the axis label.
pub fn arrivals_over_time(arrivals_ms: &[i64], completions_ms: &[i64]) -> String {
    const TITLE: &str = "Arrivals and completions over time";
    let all = arrivals_ms.iter().chain(completions_ms).copied();
    let (Some(origin), Some(last)) = (all.clone().min(), all.max()) else {
        return no_data(
            TITLE,
            300,
            "Cumulative arrivals and completions (participants) appear here once the first participant arrives.",
        );
    };
    let span = last as i128 - origin as i128;
    let (unit, unit_name) = time_unit(span);
    let x_end = (span as f64 / unit).max(1.0);
    let arrivals = steps(arrivals_ms, origin, span, unit, x_end);
    let completions = steps(completions_ms, origin, span, unit, x_end);
    let top = arrivals_ms.len().max(completions_ms.len()).max(1) as f64;
    let desc = format!(
        "{} arrivals and {} completions between {} UTC and {} UTC.",
        arrivals_ms.len(),
        completions_ms.len(),
        utc(origin),
        utc(last)
    );

    render(
        440,
        &format!("{TITLE}: cumulative number of participants who arrived and who completed"),
        &desc,
        |root| {
            title_and_legend(
                root,
                TITLE,
                &[
                    (
                        Marker::Line(BLUE),
                        format!("arrived (n = {})", arrivals_ms.len()),
                    ),
                    (
                        Marker::Line(GOLD),
                        format!("completed (n = {})", completions_ms.len()),
                    ),
                ],
            )?;
            let mut chart = below_legend(root).build_cartesian_2d(0.0..x_end, 0.0..top * 1.08)?;
            let tick = |v: &f64| number(*v);
            let count_tick = |v: &f64| {
                if (v - v.round()).abs() < 1e-9 {
                    number(*v)
                } else {
                    String::new()
                }
            };
            house_mesh(&mut chart.configure_mesh())
                .x_label_formatter(&tick)
                .y_label_formatter(&count_tick)
                .x_desc(format!(
                    "Time since the first arrival, {} UTC ({unit_name})",
                    utc(origin)
                ))
                .y_desc("Participants (cumulative count)")
                .draw()?;
            chart.draw_series(LineSeries::new(arrivals, BLUE.stroke_width(2)))?;
            chart.draw_series(LineSeries::new(completions, GOLD.stroke_width(3)))?;
            Ok(())
        },
    )
}
