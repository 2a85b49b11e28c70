//! The pictures as a paper prints them: rate axes that fit the data, a light grid at the ticks
//! alone, values ticked where there are few, the named each in a colour of their own, and a
//! heatmap's colour bar.

use super::heatmap::{rate_fill, COLOUR_BAR_BANDS};
use super::tests::{data_lines, texts};
use super::*;
use crate::engine::dynamics::Outcome;
use crate::engine::policy::{Method, Palette, NAMED_COLOURS};

fn one_facet(lines: Vec<StudyLine>) -> [StudyFacet; 1] {
    [StudyFacet { title: String::new(), lines }]
}

/// The values of the rate axis's tick labels ("2%" is 0.02).
fn percent_ticks(svg: &str) -> Vec<f64> {
    texts(svg).iter().filter_map(|t| t.strip_suffix('%')?.parse::<f64>().ok()).map(|v| v / 100.0).collect()
}

#[test]
fn rate_axes_fit_the_intervals_drawn() {
    let axis = RateAxis::fitting([0.01, 0.02, 0.11, 0.13].into_iter());
    assert_eq!((axis.lo, axis.step), (0.0, 0.02));
    assert!((axis.hi - 0.14).abs() < 1e-12, "{axis:?}");
    let high = RateAxis::fitting([0.82, 0.95].into_iter());
    assert!(high.lo >= 0.8 - 1e-12 && high.lo <= 0.82 && high.hi >= 0.95 && high.hi <= 1.0, "{high:?}");
    let none = RateAxis::fitting(std::iter::empty());
    assert_eq!((none.lo, none.hi), (0.0, 1.0));
    for ends in [[0.0, 0.0], [1.0, 1.0], [0.999, 1.0], [0.0, 1.0], [0.0004, 0.0021]] {
        let a = RateAxis::fitting(ends.into_iter());
        assert!(a.lo < a.hi && a.lo <= ends[0] + 1e-12 && a.hi >= ends[1] - 1e-12 && a.hi <= 1.0, "{ends:?}: {a:?}");
        assert!(a.ticks().len() <= 10, "{a:?}");
    }

    let line = StudyLine { method: "m2".into(), points: vec![(4.0, 0.03, [0.01, 0.05]), (5.0, 0.12, [0.1, 0.13])] };
    let svg =
        study_plot_svg("t", "pursuers", &StudyAxis::Integers, "captured", &one_facet(vec![line]), &Palette::default())
            .unwrap();
    let ticks = percent_ticks(&svg);
    let top = ticks.iter().copied().fold(0.0, f64::max);
    assert!((0.13..=0.2).contains(&top), "captured rates of 1-13% on an axis to {top}: {ticks:?}");
}

#[test]
fn the_grid_is_light_and_only_at_the_ticks() {
    let line = StudyLine {
        method: "m3".into(),
        points: vec![(0.7, 0.2, [0.1, 0.3]), (0.9, 0.3, [0.2, 0.4]), (1.3, 0.5, [0.4, 0.6])],
    };
    let svg = study_plot_svg(
        "t",
        "evader_speed",
        &StudyAxis::Numbers,
        "reached",
        &one_facet(vec![line]),
        &Palette::default(),
    )
    .unwrap();
    let texts = texts(&svg);
    // A numeric axis with few values ticks at the values.
    for v in ["0.7", "0.9", "1.3"] {
        assert!(texts.contains(&v.to_string()), "{v} ticked: {texts:?}");
    }
    assert!(!texts.contains(&"1".to_string()), "no tick between the values: {texts:?}");
    let doc = roxmltree::Document::parse(&svg).unwrap();
    let grid = css_colour(style::GRID);
    let grid_lines = doc.descendants().filter(|n| n.attribute("stroke") == Some(grid.as_str())).count();
    let y_ticks = percent_ticks(&svg).len();
    assert_eq!(grid_lines, 3 + y_ticks, "a grid line per tick and no other: {grid_lines}");
}

#[test]
fn ten_learners_and_two_policies_get_twelve_colours_of_their_own() {
    let mut names: Vec<String> = (0..10).map(|i| format!("m1:learner-{i}")).collect();
    names.extend(["policy:ppo".to_string(), "policy:sac".to_string()]);
    let lines: Vec<StudyLine> = names
        .iter()
        .enumerate()
        .map(|(i, m)| StudyLine {
            method: m.clone(),
            points: vec![(1.0, 0.05 * i as f64, [0.0, 0.5]), (2.0, 0.04 * i as f64, [0.0, 0.6])],
        })
        .collect();
    let palette = Palette::of_texts(names.iter().map(String::as_str));
    let svg = study_plot_svg("t", "pursuers", &StudyAxis::Integers, "captured", &one_facet(lines), &palette).unwrap();
    let drawn: std::collections::BTreeSet<[u8; 3]> = names.iter().map(|m| palette.colour_of(m)).collect();
    assert_eq!(drawn.len(), names.len(), "no two share a colour");
    for m in &names {
        let colour = rgb(palette.colour_of(m));
        assert!(!Method::ALL.iter().any(|k| k.info().colour == palette.colour_of(m)), "{m} in a method's colour");
        assert!(data_lines(&svg, colour).iter().any(|l| l.len() == 2 && l[0].0 != l[1].0), "{m}'s line is drawn");
    }
    // The order is fixed: the study's first learner by name takes the first colour.
    assert_eq!(palette.colour_of("m1:learner-0"), NAMED_COLOURS[0]);
}

#[test]
fn a_heatmap_has_a_colour_bar_from_0_to_100_percent() {
    let xs = ["1".to_string(), "2".to_string()];
    let ys = ["0.9".to_string(), "1".to_string()];
    let map = Heatmap { label: "m1:net".into(), rates: vec![vec![Some(0.1), Some(0.3)], vec![Some(0.6), None]] };
    let palette = Palette::of_texts(["m1:net"]);
    let svg = study_heatmap_svg("t", ("pursuers", &xs), ("evader_speed", &ys), &[map], &palette).unwrap();
    let doc = roxmltree::Document::parse(&svg).unwrap();
    let fills: Vec<&str> =
        doc.descendants().filter(|n| n.has_tag_name("rect")).filter_map(|n| n.attribute("fill")).collect();
    let bands = (0..COLOUR_BAR_BANDS)
        .filter(|k| {
            let fill = css_colour(rate_fill((*k as f64 + 0.5) / COLOUR_BAR_BANDS as f64));
            fills.contains(&fill.as_str())
        })
        .count();
    assert_eq!(bands, COLOUR_BAR_BANDS, "every band of the bar is drawn");
    let texts = texts(&svg);
    for tick in ["0%", "25%", "50%", "75%", "100%"] {
        assert!(texts.contains(&tick.to_string()), "the bar's {tick}: {texts:?}");
    }
    // The panel's caption in the learner's colour.
    let caption = doc.descendants().find(|n| n.has_tag_name("text") && n.text().is_some_and(|t| t.trim() == "m1:net"));
    let fill = caption.and_then(|n| n.attribute("fill")).unwrap_or_default();
    assert_eq!(fill, css_colour(rgb(NAMED_COLOURS[0])));
}

#[test]
fn trajectory_panels_side_by_side_share_one_square_of_the_plane() {
    use crate::engine::episode::Trajectory;
    let game = |reach: f64| Trajectory {
        dt: 0.01,
        target: [5.0, 5.0],
        stride: 1,
        evader: (0..20).map(|k| [k as f64 * reach / 20.0, 0.0]).collect(),
        pursuers: (0..20).map(|_| vec![[0.0, 1.0]]).collect(),
        actions: vec![0; 19],
    };
    let (near, far) = (game(1.0), game(9.0));
    let panel = |t: &'static str, trajectory| TrajectoryPanel {
        title: t.into(),
        trajectory,
        capture_radius: 0.01,
        target_radius: 0.5,
        outcome: Outcome::Timeout,
        final_time: 0.2,
        active: Vec::new(),
    };
    let svg = trajectories_svg(&[panel("short", &near), panel("long", &far)]).unwrap();
    let texts = texts(&svg);
    // Each panel's axes tick the same values: the one square that holds both games.
    let ticks: Vec<&String> = texts.iter().filter(|t| t.parse::<f64>().is_ok()).collect();
    let (left, right) = ticks.split_at(ticks.len() / 2);
    assert_eq!(left, right, "{texts:?}");
    assert!(ticks.iter().any(|t| t.parse::<f64>().unwrap() >= 8.0), "the long game's reach shown: {ticks:?}");
    // The target's disk at its true radius (0.5 of a square about 9.9 wide, 376 px), outlined.
    let doc = roxmltree::Document::parse(&svg).unwrap();
    let radii: Vec<f64> = doc
        .descendants()
        .filter(|n| n.has_tag_name("circle") && n.attribute("stroke") == Some("#000000"))
        .filter_map(|n| n.attribute("r")?.parse().ok())
        .collect();
    assert_eq!(radii.len(), 2, "a target disk per panel");
    assert!(radii.iter().all(|r| (15.0..=22.0).contains(r)), "{radii:?}");
}

#[test]
fn seeds_are_drawn_as_their_mean_within_the_band_of_least_to_greatest() {
    // Three seeds' smoothed values; the third stops at episode 2 (it converged early).
    let series = vec![
        vec![(0.0, 1.0), (2.0, 3.0), (4.0, 5.0)],
        vec![(0.0, 3.0), (2.0, 1.0), (4.0, 7.0)],
        vec![(0.0, 5.0), (2.0, 2.0)],
    ];
    let band = seed_band(&series, &[0.0, 1.0, 2.0, 4.0, 6.0]);
    assert_eq!(band[0], (0.0, 3.0, 1.0, 5.0));
    // Between logged episodes, each seed's last value counts.
    assert_eq!(band[1], (1.0, 3.0, 1.0, 5.0));
    assert_eq!(band[2], (2.0, 2.0, 1.0, 3.0));
    assert_eq!(band[3], (4.0, 6.0, 5.0, 7.0), "the stopped seed counts no more");
    assert_eq!(band.len(), 4, "no band past every seed's end");

    use crate::engine::training::EpisodeLog;
    let log = |seed: u64, episodes: u64| -> Vec<EpisodeLog> {
        (0..episodes)
            .map(|i| EpisodeLog {
                episode: i,
                outcome: if (i + seed).is_multiple_of(3) { Outcome::Captured } else { Outcome::Reached },
                stages: 10,
                episode_return: (i * (seed + 1)) as f64 * 0.01,
                delta_w: 0.1,
                weights: None,
                loss: Some(1.0 / (i + 1 + seed) as f64),
            })
            .collect()
    };
    let groups = [
        SeedGroup { label: "m1:a".into(), colour: rgb(NAMED_COLOURS[0]), runs: (0..5).map(|s| log(s, 900)).collect() },
        SeedGroup { label: "m1:b".into(), colour: rgb(NAMED_COLOURS[1]), runs: (0..3).map(|s| log(s, 600)).collect() },
    ];
    let svg = training_bands_svg("bands", &groups).unwrap();
    let doc = roxmltree::Document::parse(&svg).unwrap();
    for g in &groups {
        let hex = css_colour(g.colour);
        let bands =
            doc.descendants().filter(|n| n.has_tag_name("polygon") && n.attribute("fill") == Some(hex.as_str()));
        assert_eq!(bands.count(), 3, "{}: a band on each of the return, captured and loss panels", g.label);
        let means = data_lines(&svg, g.colour).into_iter().filter(|l| l.len() > 100).count();
        assert_eq!(means, 3, "{}: a mean line on each panel", g.label);
    }
    let texts = texts(&svg);
    assert!(texts.iter().any(|t| t == "5 seeds, min-max"), "{texts:?}");
    // At most BAND_POINTS points a line, however long the runs.
    let longest = data_lines(&svg, groups[0].colour).iter().map(Vec::len).max().unwrap();
    assert!(longest <= BAND_POINTS + 1, "{longest}");
}
