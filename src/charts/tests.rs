use super::training::moving_average;
use super::DecisionTiming;
use super::*;
use crate::engine::dynamics::Outcome;
use crate::engine::episode::Trajectory;
use crate::engine::policy::Palette;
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
    // The legend names bars by filled boxes, not lines, in colours no method has.
    assert!(bars[6..].iter().all(|b| b.1 == 12.0), "{bars:?}");
    for RGBColor(r, g, b) in OUTCOME_FILLS {
        let hex = format!("#{r:02X}{g:02X}{b:02X}");
        assert!(!svg.split("<polyline").skip(1).any(|l| l.contains(&format!("stroke=\"{hex}\""))), "a line in {hex}");
        let method = crate::engine::policy::Method::ALL.iter().find(|m| m.info().colour == [r, g, b]);
        assert!(method.is_none(), "the outcome fill {hex} is {method:?}'s colour");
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
        target_radius: 0.01,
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
        target_radius: 0.01,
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
    assert!(!svg.contains("step size alpha") && !svg.contains("exploration beta"));
    let schedule = crate::engine::training::TrainingSpec::paper().schedule();
    let with_rates = training_curve_svg("weights 1", &log, Some(&schedule)).unwrap();
    assert!(with_rates.contains("step size alpha") && with_rates.contains("exploration beta"));
    assert!(with_rates.contains(">\nalpha\n<") && with_rates.contains(">\nbeta\n<"));
    assert!(with_rates.matches("<polyline").count() > svg.matches("<polyline").count());
    // The paper's alpha falls below the floor at episode 110, marked on two panels.
    assert!(!svg.contains("alpha &lt; 1e-6"), "no schedule, no mark");
    assert_eq!(with_rates.matches("from episode 110").count(), 2, "{with_rates}");
    assert_eq!(with_rates.matches(">\nalpha &lt; 1e-6\n<").count(), 2, "{with_rates}");
    // A network's log has a loss and no weights: a loss panel instead of the weights one.
    let network: Vec<EpisodeLog> = log
        .iter()
        .map(|e| EpisodeLog { weights: None, loss: Some(1.0 / (e.episode + 1) as f64), ..e.clone() })
        .collect();
    let svg = training_curve_svg("weights 2", &network, Some(&schedule)).unwrap();
    assert!(svg.contains("loss (50-ep. mean)") && !svg.contains(">\nw1\n<"));
    assert!(!with_rates.contains("loss (50-ep. mean)"));
    let facets = [StudyFacet {
        title: String::new(),
        lines: vec![StudyLine { method: "m2".into(), points: vec![(4.0, 0.2, [0.1, 0.3]), (5.0, 0.4, [0.3, 0.5])] }],
    }];
    let svg =
        study_plot_svg("study", "pursuers", &StudyAxis::Integers, "captured", &facets, &Palette::default()).unwrap();
    assert!(svg.contains("m2") && svg.contains("pursuers"));

    let xs = ["1".to_string(), "2".to_string(), "3".to_string()];
    let ys = ["0.5".to_string(), "1".to_string()];
    let map = Heatmap { label: "M-2".into(), rates: vec![vec![Some(0.25), Some(0.5), None], vec![Some(1.0); 3]] };
    let svg =
        study_heatmap_svg("study", ("pursuers", &xs), ("evader_speed", &ys), &[map], &Palette::default()).unwrap();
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

/// The text of every `<text>` element of an SVG.
pub(super) fn texts(svg: &str) -> Vec<String> {
    let doc = roxmltree::Document::parse(svg).expect("valid XML");
    doc.descendants().filter(|n| n.has_tag_name("text")).map(|n| n.text().unwrap_or("").trim().to_string()).collect()
}

/// The box (x0, y0, x1, y1) of every legend: the rectangles stroked with the legend frame's
/// colour.
fn legend_boxes(svg: &str) -> Vec<(f64, f64, f64, f64)> {
    let doc = roxmltree::Document::parse(svg).unwrap();
    let frame = style::css_colour(style::LEGEND_FRAME);
    doc.descendants()
        .filter(|n| n.has_tag_name("rect") && n.attribute("stroke") == Some(frame.as_str()))
        .map(|n| {
            let number = |a: &str| n.attribute(a).unwrap().parse::<f64>().unwrap();
            let (x, y) = (number("x"), number("y"));
            (x, y, x + number("width"), y + number("height"))
        })
        .collect()
}

/// Every polyline stroked with `colour` but the legends' line samples (22 px, level) and the
/// strokes of cross markers (short diagonals).
pub(super) fn data_lines(svg: &str, colour: RGBColor) -> Vec<Vec<(f64, f64)>> {
    let doc = roxmltree::Document::parse(svg).unwrap();
    let stroke = style::css_colour(colour);
    doc.descendants()
        .filter(|n| n.has_tag_name("polyline") && n.attribute("stroke") == Some(stroke.as_str()))
        .map(|n| {
            n.attribute("points")
                .unwrap()
                .split_whitespace()
                .map(|p| {
                    let (x, y) = p.split_once(',').unwrap();
                    (x.parse::<f64>().unwrap(), y.parse::<f64>().unwrap())
                })
                .collect::<Vec<_>>()
        })
        .filter(|line| !matches!(line.as_slice(), [a, b] if a.1 == b.1 && (b.0 - a.0).abs() == 22.0))
        .filter(|line| {
            !matches!(line.as_slice(), [a, b] if (b.0 - a.0).abs() == (b.1 - a.1).abs() && (b.0 - a.0).abs() <= 10.0)
        })
        // A plus marker's arms.
        .filter(|line| {
            !matches!(line.as_slice(), [a, b] if (a.0 == b.0 || a.1 == b.1) && (b.0 - a.0).abs() + (b.1 - a.1).abs() <= 10.0)
        })
        .collect()
}

fn line_points(svg: &str, colour: RGBColor) -> Vec<(f64, f64)> {
    data_lines(svg, colour).concat()
}

/// No legend box holds a point of a data line drawn in any of `colours`.
fn assert_legends_off_the_data(svg: &str, colours: &[RGBColor]) {
    let boxes = legend_boxes(svg);
    assert!(!boxes.is_empty(), "a legend is drawn");
    for &colour in colours {
        let points = line_points(svg, colour);
        assert!(!points.is_empty(), "a line in {}", style::css_colour(colour));
        for (x0, y0, x1, y1) in &boxes {
            let inside = points.iter().filter(|(x, y)| x >= x0 && x <= x1 && y >= y0 && y <= y1).count();
            assert_eq!(
                inside,
                0,
                "{inside} points of {} inside the legend {:?}",
                style::css_colour(colour),
                (x0, y0, x1, y1)
            );
        }
    }
}

/// Every `font-size` an SVG writes, in px.
fn font_sizes(svg: &str) -> Vec<f64> {
    svg.split("font-size=\"").skip(1).map(|rest| rest.split('"').next().unwrap().parse().unwrap()).collect()
}

fn study_facets() -> Vec<StudyFacet> {
    ["evader_speed = 0.9", "evader_speed = 1"]
        .iter()
        .enumerate()
        .map(|(k, title)| StudyFacet {
            title: title.to_string(),
            lines: ["m1", "m2", "m3", "seek", "m1:net"]
                .iter()
                .enumerate()
                .map(|(i, m)| StudyLine {
                    method: m.to_string(),
                    // Rates near the top left, where a legend inside the plot would sit.
                    points: vec![(0.0, 0.95 - 0.01 * i as f64, [0.9, 1.0]), (1.0, 0.1 * (k + i) as f64, [0.0, 0.6])],
                })
                .collect(),
        })
        .collect()
}

#[test]
fn study_plots_are_faceted_coloured_by_method_with_the_legend_beside_them() {
    let axis = StudyAxis::Categories(vec!["relay".into(), "relay_intercept".into()]);
    let facets = study_facets();
    let palette = Palette::of_texts(facets.iter().flat_map(|f| &f.lines).map(|l| l.method.as_str()));
    let svg = study_plot_svg("study", "pursuit", &axis, "captured", &facets, &palette).unwrap();
    let texts = texts(&svg);
    // A facet per setting of the other parameters, each captioned with it.
    assert!(texts.contains(&"evader_speed = 0.9".to_string()) && texts.contains(&"evader_speed = 1".to_string()));
    // The categorical axis is labelled with the values' names, once per facet, and no number.
    assert_eq!(texts.iter().filter(|t| *t == "relay").count(), 2, "{texts:?}");
    assert_eq!(texts.iter().filter(|t| *t == "relay_intercept").count(), 2);
    assert!(!texts.iter().any(|t| ["0", "0.5", "1", "-0.5", "1.5"].contains(&t.as_str())), "{texts:?}");
    // A method has one colour on every facet; the legend lists each method once.
    let colours: Vec<RGBColor> =
        ["m1", "m2", "m3", "seek", "m1:net"].iter().map(|m| rgb(palette.colour_of(m))).collect();
    let mut distinct = colours.clone();
    distinct.dedup();
    assert_eq!(distinct.len(), 5, "five methods, five colours");
    for (m, &colour) in ["m1", "m2"].iter().zip(&colours) {
        // A categorical axis: points with their intervals, never joined across categories.
        let lines = data_lines(&svg, colour);
        assert!(lines.iter().all(|l| l[0].0 == l[l.len() - 1].0), "{m}: only vertical interval bars: {lines:?}");
        assert_eq!(lines.len(), 4, "{m}: an interval at each of two categories on each of two facets");
        assert_eq!(texts.iter().filter(|t| t == m).count(), 1, "{m} once in the legend");
    }
    // At one category the methods' intervals stand apart.
    let xs: std::collections::BTreeSet<i64> =
        colours.iter().flat_map(|&c| data_lines(&svg, c)).map(|l| l[0].0 as i64).collect();
    assert!(xs.len() >= 4 * 5, "five methods side by side at four places: {xs:?}");
    assert_legends_off_the_data(&svg, &colours);
    let sizes = font_sizes(&svg);
    assert!(!sizes.is_empty() && sizes.iter().all(|&px| px >= style::MIN_FONT_PX), "{sizes:?}");
}

#[test]
fn integer_parameters_get_integer_ticks() {
    let facets = [StudyFacet {
        title: String::new(),
        lines: vec![StudyLine { method: "m2".into(), points: vec![(4.0, 0.2, [0.1, 0.3]), (5.0, 0.4, [0.3, 0.5])] }],
    }];
    let svg =
        study_plot_svg("study", "pursuers", &StudyAxis::Integers, "captured", &facets, &Palette::default()).unwrap();
    let texts = texts(&svg);
    assert!(texts.contains(&"4".to_string()) && texts.contains(&"5".to_string()), "{texts:?}");
    let fractional = texts.iter().filter(|t| t.parse::<f64>().is_ok_and(|v| v.fract() != 0.0)).collect::<Vec<_>>();
    assert!(fractional.is_empty(), "no tick between integers: {fractional:?}");
}

/// A log axis' labels: each a power of ten ("1e-6", "0.01", "1", "10", "100").
fn is_power_of_ten(label: &str) -> bool {
    label.parse::<f64>().is_ok_and(|v| v > 0.0 && (v.log10() - v.log10().round()).abs() < 1e-12)
}

#[test]
fn log_axes_have_decade_ticks_and_legends_stay_off_the_curves() {
    use crate::engine::training::EpisodeLog;
    let log: Vec<EpisodeLog> = (0..2000)
        .map(|i| EpisodeLog {
            episode: i,
            outcome: if i % 3 == 0 { Outcome::Captured } else { Outcome::Reached },
            stages: 10,
            episode_return: (i as f64).sqrt(),
            delta_w: 0.9f64.powi(i as i32 / 8),
            weights: Some([1.0, 4.0 - 1.0 / (i + 1) as f64, 3.0, 2.0]),
            loss: None,
        })
        .collect();
    let schedule = crate::engine::training::TrainingSpec::paper().schedule();
    let svg = training_curve_svg("weights 1", &log, Some(&schedule)).unwrap();
    let texts = texts(&svg);
    // The y labels of the log panels are the powers of ten, with nothing like "0.99999999998".
    let decades: Vec<&String> = texts.iter().filter(|t| t.starts_with("1e")).collect();
    assert!(decades.len() >= 6, "{texts:?}");
    assert!(decades.iter().all(|t| is_power_of_ten(t)), "{decades:?}");
    assert!(!texts.iter().any(|t| t.contains("9999") || t.contains("0000001") || t.ends_with('.')), "{texts:?}");
    // Episode ticks are whole numbers.
    assert!(texts.contains(&"2000".to_string()) || texts.contains(&"1500".to_string()), "{texts:?}");
    assert_legends_off_the_data(&svg, &[OUTCOME_FILLS[0], OUTCOME_FILLS[1]]);
    let sizes = font_sizes(&svg);
    assert!(!sizes.is_empty() && sizes.iter().all(|&px| px >= style::MIN_FONT_PX), "{sizes:?}");
}

#[test]
fn the_cost_plot_shows_every_method_with_its_own_marker_on_decades() {
    use crate::engine::policy::Method;
    // M-1 and M-3 cost the same: they must both stay visible.
    let timings: Vec<DecisionTiming> = Method::ALL
        .iter()
        .flat_map(|&method| {
            let base = if method == Method::M2 { 10.0 } else { 1.0 };
            [1usize, 5, 20].map(|n| DecisionTiming { method, pursuers: n, median_us: base * n as f64, p90_us: 2.0 })
        })
        .collect();
    let svg = cost_svg(&timings).unwrap();
    let texts = texts(&svg);
    let y_labels: Vec<&String> = texts.iter().filter(|t| is_power_of_ten(t) && t.contains(['e', '.'])).collect();
    assert!(!y_labels.is_empty() || texts.contains(&"100".to_string()), "{texts:?}");
    let colours: Vec<RGBColor> = Method::ALL.iter().map(|m| method_colour(m.as_str())).collect();
    assert_legends_off_the_data(&svg, &colours);
    // Distinct markers: M-1 circles, M-2 squares, M-3 triangles, seek diamonds.
    let doc = roxmltree::Document::parse(&svg).unwrap();
    let filled = |tag: &str, colour: RGBColor| {
        let fill = style::css_colour(colour);
        doc.descendants().filter(|n| n.has_tag_name(tag) && n.attribute("fill") == Some(fill.as_str())).count()
    };
    assert_eq!(filled("circle", colours[0]), 3 + 1, "M-1: a circle per point and in the legend");
    assert_eq!(filled("rect", colours[1]), 3 + 1, "M-2: squares");
    assert_eq!(filled("polygon", colours[2]), 3 + 1, "M-3: triangles");
    assert_eq!(filled("polygon", colours[3]), 3 + 1, "seek: diamonds");
    let sizes = font_sizes(&svg);
    assert!(!sizes.is_empty() && sizes.iter().all(|&px| px >= style::MIN_FONT_PX), "{sizes:?}");
}

#[test]
fn every_picture_writes_text_of_at_least_the_least_font_size() {
    let methods = vec![("m2".to_string(), stats(30, 60, 10))];
    let xs = ["relay".to_string(), "relay_intercept".to_string()];
    let ys = ["0.9".to_string(), "1".to_string()];
    let map = Heatmap { label: "m2".into(), rates: vec![vec![Some(0.25), Some(0.5)], vec![Some(1.0), None]] };
    let t = Trajectory {
        dt: 0.01,
        target: [5.0, 5.0],
        stride: 1,
        evader: (0..5).map(|k| [k as f64, 0.0]).collect(),
        pursuers: (0..5).map(|_| vec![[0.0, 1.0]]).collect(),
        actions: vec![0; 4],
    };
    for svg in [
        rates_svg("rates", &methods).unwrap(),
        study_heatmap_svg("study", ("pursuit", &xs), ("evader_speed", &ys), &[map.clone(), map], &Palette::default())
            .unwrap(),
        trajectories_svg(&[panel_of(&t)]).unwrap(),
    ] {
        let sizes = font_sizes(&svg);
        assert!(!sizes.is_empty() && sizes.iter().all(|&px| px >= style::MIN_FONT_PX), "{sizes:?}");
    }
}

#[test]
fn compared_runs_are_never_drawn_in_a_methods_a_learners_or_a_policys_colour() {
    use crate::engine::policy::{Method, NAMED_COLOURS};
    let taken: Vec<[u8; 3]> = Method::ALL.iter().map(|m| m.info().colour).chain(NAMED_COLOURS).collect();
    for RGBColor(r, g, b) in crate::charts::RUN_COLOURS {
        assert!(!taken.contains(&[r, g, b]), "run colour {r},{g},{b} is a method's, a learner's or a policy's");
    }
    let distinct: std::collections::BTreeSet<_> = crate::charts::RUN_COLOURS.iter().map(|c| (c.0, c.1, c.2)).collect();
    assert_eq!(distinct.len(), crate::charts::RUN_COLOURS.len());
}
