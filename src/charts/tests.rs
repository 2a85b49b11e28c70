use super::training::moving_average;
use super::*;
use crate::bench::DecisionTiming;
use crate::engine::dynamics::Outcome;
use crate::engine::episode::Trajectory;
use crate::engine::stats::MethodStats;
use crate::engine::stats::StatsAccumulator;

fn stats(captured: u64, reached: u64, timeout: u64) -> MethodStats {
    let mut acc = StatsAccumulator::default();
    for (outcome, n) in [(Outcome::Captured, captured), (Outcome::Reached, reached), (Outcome::Timeout, timeout)] {
        for _ in 0..n {
            acc.add(outcome, 10, 1.0);
        }
    }
    acc.stats()
}

/// (fill, height) of every filled bar rectangle in an SVG.
pub(crate) fn bars(svg: &str) -> Vec<(String, f64)> {
    let fills: Vec<String> = OUTCOME_FILLS.iter().map(|c| format!("#{:02X}{:02X}{:02X}", c.0, c.1, c.2)).collect();
    svg.split("<rect")
        .skip(1)
        .filter_map(|r| {
            let attr = |name: &str| {
                r.split(&format!("{name}=\"")).nth(1).and_then(|rest| rest.split('"').next()).map(str::to_string)
            };
            let fill = attr("fill")?;
            if !fills.contains(&fill) {
                return None;
            }
            Some((fill, attr("height")?.parse().ok()?))
        })
        .collect()
}

#[test]
fn bar_heights_are_the_rates() {
    let methods = vec![("M-2".to_string(), stats(30, 60, 10)), ("M-3".to_string(), stats(50, 50, 0))];
    let svg = rates_svg("rates", &methods).unwrap();
    let bars = bars(&svg);
    assert_eq!(bars.len(), 6 + 3, "six bars and three legend swatches: {bars:?}");
    // The three bars of a method add up to the full axis, and each is its share of it.
    let full: f64 = bars[..3].iter().map(|b| b.1).sum();
    assert!((bars[3..6].iter().map(|b| b.1).sum::<f64>() - full).abs() <= 2.0);
    for (bar, rate) in bars[..6].iter().zip([0.3, 0.6, 0.1, 0.5, 0.5, 0.0]) {
        assert!((bar.1 - rate * full).abs() <= 1.5, "{bar:?} for {rate} of {full}");
    }
}

#[test]
fn a_trajectory_has_one_path_per_player_and_capture_disks() {
    let t = Trajectory {
        dt: 0.01,
        target: [5.0, 5.0],
        stride: 1,
        evader: (0..50).map(|k| [k as f64 * 0.1, 0.0]).collect(),
        pursuers: (0..50).map(|k| vec![[0.0, 1.0 + k as f64 * 0.05], [4.0, -1.0]]).collect(),
        actions: vec![2; 49],
    };
    let panel = TrajectoryPanel {
        title: "M-1".into(),
        trajectory: &t,
        capture_radius: 0.01,
        outcome: Outcome::Reached,
        final_time: 0.49,
        active: Vec::new(),
    };
    let svg = trajectories_svg(&[panel.clone(), TrajectoryPanel { title: "M-2".into(), ..panel }]).unwrap();
    // Two panels, each with two pursuer paths and one evader path.
    let paths = |color: &str| svg.split("<polyline").filter(|p| p.split('>').next().unwrap().contains(color)).count();
    assert_eq!((paths("#B2182B"), paths("#4DAF4A")), (4, 2), "{svg}");
    assert!(svg.contains("M-1: reached at t = 0.49") && svg.contains("M-2"));
    let disks = svg.matches("<circle").count();
    // Two pursuers x (8 along + the end) disks per panel, plus the target dot.
    assert_eq!(disks, 2 * (2 * 9 + 1));

    // Pursuer 0 active for the first 20 frames, pursuer 1 after: two thick stretches, and
    // every disk frame's active pursuer filled.
    let active: Vec<Option<usize>> = (0..50).map(|k| Some(usize::from(k >= 20))).collect();
    let marked = TrajectoryPanel { active, ..panel_of(&t) };
    let svg = trajectories_svg(&[marked]).unwrap();
    let thick = svg
        .split("<polyline")
        .map(|p| p.split('>').next().unwrap())
        .filter(|tag| tag.contains("#B2182B") && tag.contains("stroke-width=\"3\""))
        .count();
    assert_eq!(thick, 2);
    let filled = svg.split("<circle").filter(|c| c.split('>').next().unwrap().contains("fill=\"#B2182B\"")).count();
    assert_eq!(filled, 9, "one filled disk per disk frame");
}

fn panel_of(t: &Trajectory) -> TrajectoryPanel<'_> {
    TrajectoryPanel {
        title: "M-1".into(),
        trajectory: t,
        capture_radius: 0.01,
        outcome: Outcome::Reached,
        final_time: 0.49,
        active: Vec::new(),
    }
}

#[test]
fn moving_averages_start_short() {
    assert_eq!(moving_average(&[1.0, 3.0, 5.0, 7.0], 2), vec![1.0, 2.0, 4.0, 6.0]);
}

#[test]
fn curves_and_study_plots_draw() {
    use crate::engine::training::EpisodeLog;
    let log: Vec<EpisodeLog> = (0..120)
        .map(|i| EpisodeLog {
            episode: i,
            outcome: if i % 3 == 0 { Outcome::Captured } else { Outcome::Reached },
            stages: 10,
            episode_return: i as f64 * 0.01,
            delta_w: if i < 100 { 1.0 / (i + 1) as f64 } else { 0.0 },
            weights: Some([i as f64, 1.0, -1.0, 0.5]),
            loss: None,
        })
        .collect();
    let svg = training_curve_svg("weights 1", &log, None).unwrap();
    assert!((1..=4).all(|i| svg.contains(&format!(">\nw{i}\n<"))), "a legend entry per weight");
    assert!(!svg.contains("alpha, beta"));
    let schedule = crate::engine::training::TrainingSpec::paper().schedule();
    let with_rates = training_curve_svg("weights 1", &log, Some(&schedule)).unwrap();
    assert!(with_rates.contains("alpha, beta") && with_rates.contains(">\nbeta\n<"));
    assert!(with_rates.matches("<polyline").count() > svg.matches("<polyline").count());
    // The paper's alpha falls below the floor at episode 110, marked on two panels.
    assert!(!svg.contains("alpha &lt; 1e-6"), "no schedule, no mark");
    assert_eq!(with_rates.matches("alpha &lt; 1e-6 from episode 110").count(), 2, "{with_rates}");
    // A network's log has a loss and no weights: a loss panel instead of the weights one.
    let network: Vec<EpisodeLog> = log
        .iter()
        .map(|e| EpisodeLog { weights: None, loss: Some(1.0 / (e.episode + 1) as f64), ..e.clone() })
        .collect();
    let svg = training_curve_svg("weights 2", &network, Some(&schedule)).unwrap();
    assert!(svg.contains("loss (50-ep. mean)") && !svg.contains(">\nw1\n<"));
    assert!(!with_rates.contains("loss (50-ep. mean)"));
    let lines = vec![StudyLine { label: "M-2".into(), points: vec![(4.0, 0.2, [0.1, 0.3]), (5.0, 0.4, [0.3, 0.5])] }];
    let svg = study_plot_svg("study", "pursuers", "captured", &lines).unwrap();
    assert!(svg.contains("M-2") && svg.contains("pursuers"));

    let xs = ["1".to_string(), "2".to_string(), "3".to_string()];
    let ys = ["0.5".to_string(), "1".to_string()];
    let map = Heatmap { label: "M-2".into(), rates: vec![vec![Some(0.25), Some(0.5), None], vec![Some(1.0); 3]] };
    let svg = study_heatmap_svg("study", ("pursuers", &xs), ("evader_speed", &ys), &[map]).unwrap();
    assert!(svg.contains("25.0%") && svg.contains("100.0%") && svg.contains("evader_speed"));
    let darkest = format!("fill=\"#{:02X}{:02X}{:02X}\"", 103, 0, 13);
    assert_eq!(svg.matches(&darkest).count(), 3, "the three cells at 100%");
}

#[test]
fn the_cost_plot_has_a_line_per_method() {
    use crate::engine::policy::Method;
    let timings: Vec<DecisionTiming> = [Method::M1, Method::M2]
        .iter()
        .flat_map(|&method| {
            [1usize, 5, 20].map(|n| DecisionTiming { method, pursuers: n, median_us: n as f64, p90_us: 2.0 * n as f64 })
        })
        .collect();
    let svg = cost_svg(&timings).unwrap();
    assert!(svg.matches("<polyline").count() >= 2, "{svg}");
    assert!(svg.contains("M-1") && svg.contains("M-2"));
}

#[test]
fn text_with_control_characters_still_makes_valid_xml() {
    let stats: MethodStats = serde_json::from_value(serde_json::json!({
        "episodes": 10, "mean_stages": 3.0, "mean_time_to_target": null,
        "captured": {"count": 2, "rate": 0.2, "ci95": [0.05, 0.5]},
        "reached": {"count": 8, "rate": 0.8, "ci95": [0.5, 0.95]},
        "timeout": {"count": 0, "rate": 0.0, "ci95": [0.0, 0.3]}
    }))
    .unwrap();
    let svg = rates_svg("Study 1 (a\u{0}b\u{1}<c>&)", &[("m2".into(), stats)]).unwrap();
    roxmltree::Document::parse(&svg).expect("valid XML");
    assert!(svg.contains("ab&lt;c&gt;&amp;") || svg.contains("ab&lt;c>&amp;"), "{svg}");
}
