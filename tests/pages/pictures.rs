//! Every page and its pictures: no console errors, facets and legends beside the data, prints
//! rendered by Chromium.

use super::*;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_page_renders_its_jobs_without_console_errors() {
    let Some(browser) = Browser::start().await else { return };
    let dir = tempfile::tempdir().unwrap();
    let s = ServerProcess::start(&dir.path().join("pegq.db"), &["--name", "dashboard", "--workers", "2"], &[]);
    let c = client();

    let train = finished_job(&c, &s, "train", json!({"episodes": 300, "seed": 3})).await;
    let weights_id = train["result"]["weights_id"].as_i64().unwrap();
    let methods = ["m1", "m2", "m3", "seek"];
    let eval = finished_job(
        &c,
        &s,
        "evaluate",
        json!({"methods": methods, "weights_id": weights_id, "pursuers": 3, "episodes": 120, "seed": 4}),
    )
    .await;
    let evaluation_id = eval["result"]["evaluation_id"].as_i64().unwrap();
    let study = finished_job(
        &c,
        &s,
        "study",
        json!({"name": "pages", "methods": ["m2", "seek"], "episodes": 60,
               "vary": {"pursuers": [2, 3], "evader_speed": [0.8, 1.2]}}),
    )
    .await;
    let study_id = study["result"]["study_id"].as_i64().unwrap();

    // The jobs, newest first, each linking to its result.
    browser.visit(&s.url("/")).await;
    assert_eq!(browser.count("table.jobs tbody tr").await, 3);
    for href in [
        format!("/ui/weights/{weights_id}"),
        format!("/ui/evaluations/{evaluation_id}"),
        format!("/ui/studies/{study_id}"),
    ] {
        assert_eq!(browser.count(&format!("table.jobs a[href='{href}']")).await, 1, "a link to {href}");
    }
    let first_row =
        browser.eval("document.querySelector('table.jobs tbody tr td:nth-child(2)').textContent.trim()").await;
    assert_eq!(first_row, json!(study["id"].to_string()));
    assert_eq!(browser.count("progress[data-job-bar]").await, 3);
    // The live workers: this server, with what it did, as GET /v1/workers lists it.
    let (_, list) = get(&c, s.url("/v1/workers")).await;
    let w = &list["workers"][0];
    let cells = browser
        .eval("Array.from(document.querySelectorAll('table.workers tbody tr td')).slice(0, 7).map(td => td.textContent.trim())")
        .await;
    let stored = w["episodes_stored"].to_string();
    assert_eq!(cells, json!(["dashboard", w["host"], "2", "0", "0", "3", stored]), "{list}");
    browser.screenshot("jobs").await;
    // Filters narrow the list.
    browser.visit(&s.url("/?kind=train&status=succeeded")).await;
    assert_eq!(browser.count("table.jobs tbody tr").await, 1);

    // The evaluation: a bar per method and outcome whose height is its rate, and episodes.
    browser.visit(&s.url(&format!("/ui/evaluations/{evaluation_id}"))).await;
    let (_, e) = get(&c, s.url(&format!("/v1/evaluations/{evaluation_id}"))).await;
    let fills = ["#252525", "#888888", "#DADADA"];
    let heights = browser
        .eval(&format!(
            "Array.from(document.querySelectorAll('#rates svg rect')).filter(r => {fills:?}.includes(r.getAttribute('fill')))
                .map(r => Number(r.getAttribute('height')))"
        ))
        .await;
    let heights: Vec<f64> = heights.as_array().unwrap().iter().map(|h| h.as_f64().unwrap()).collect();
    assert!(heights.len() >= 3 * methods.len(), "a bar per method and outcome, then the legend: {heights:?}");
    let full: f64 = heights[..3].iter().sum();
    let mut labels: Vec<&str> = methods.to_vec();
    labels.sort_by_key(|m| *m); // bars follow the methods' order: m1, m2, m3, seek
    for (k, method) in labels.iter().enumerate() {
        for (j, outcome) in ["captured", "reached", "timeout"].iter().enumerate() {
            let rate = e["methods"][method][outcome]["rate"].as_f64().unwrap();
            assert!((heights[3 * k + j] - rate * full).abs() <= 1.5, "{method} {outcome}");
        }
    }
    assert_eq!(browser.count("table.rates tbody tr").await, methods.len());
    // M-1's weights are described in a line, not listed number by number.
    let weights = browser
        .eval("Array.from(document.querySelectorAll('.setting div')).filter(d => d.querySelector('.k').textContent === 'weights').map(d => d.querySelector('.v').textContent)")
        .await;
    assert!(weights[0].as_str().is_some_and(|w| w.starts_with("linear [") && !w.contains('{')), "{weights}");
    // Each method keyed in the colour its lines have in every picture.
    let swatches = browser
        .eval("Array.from(document.querySelectorAll('table.rates .swatch rect')).map(r => r.getAttribute('fill'))")
        .await;
    assert_eq!(swatches, json!(["#2166AC", "#B2182B", "#1B7837", "#404040"]), "M-1, M-2, M-3, seek");
    assert_eq!(browser.count("table.episodes tbody tr").await, 50, "the first page of episodes");
    assert!(browser.count("a[href*='/episodes/0?method=m1']").await >= 1);
    // Every game in one download: the link's CSV has a row per game.
    assert_eq!(download_rows(&browser, "a[download][href$='/episodes.csv']").await, 120);
    browser.screenshot("evaluation").await;
    prints_render_in_chromium(&browser, &s, 1).await;
    // Filtered by method and outcome: only those rows.
    browser.visit(&s.url(&format!("/ui/evaluations/{evaluation_id}?method=m2&outcome=captured"))).await;
    let outcomes = browser
        .eval("Array.from(document.querySelectorAll('table.episodes tbody tr')).map(r => r.children[1].textContent + ' ' + r.children[2].textContent)")
        .await;
    let captured_m2 = e["methods"]["m2"]["captured"]["count"].as_u64().unwrap() as usize;
    assert_eq!(outcomes.as_array().unwrap().len(), captured_m2.min(50));
    assert!(outcomes.as_array().unwrap().iter().all(|o| o == "m2 captured"), "{outcomes}");

    // One game, every method side by side: one path per player per panel, capture disks, the
    // active pursuer marked.
    browser.visit(&s.url(&format!("/ui/evaluations/{evaluation_id}/episodes/5"))).await;
    let panels = methods.len();
    assert_eq!(browser.count(&stroked("#B2182B", 1, "#trajectory")).await, 3 * panels, "three pursuers a panel");
    assert_eq!(browser.count(&stroked("#4DAF4A", 3, "#trajectory")).await, panels, "one evader a panel");
    assert!(browser.count(&stroked("#B2182B", 3, "#trajectory")).await >= panels, "the active pursuer's path");
    assert!(browser.count("#trajectory circle").await >= panels * 3 * 2, "capture disks");
    assert_eq!(browser.count("table.plays tbody tr").await, panels);
    browser.screenshot("episode").await;
    prints_render_in_chromium(&browser, &s, panels).await;
    browser.visit(&s.url(&format!("/ui/evaluations/{evaluation_id}/episodes/5?method=m1"))).await;
    assert_eq!(browser.count(&stroked("#4DAF4A", 3, "#trajectory")).await, 1);
    assert_eq!(browser.count("a[aria-current='page']").await, 1);

    // The training curves: return, outcome shares, four weights, |delta w|, alpha and beta.
    browser.visit(&s.url(&format!("/ui/weights/{weights_id}"))).await;
    let texts =
        browser.eval("Array.from(document.querySelectorAll('#curve svg text')).map(t => t.textContent.trim())").await;
    for label in ["w1", "w2", "w3", "w4", "|delta w|", "step size alpha", "exploration beta", "captured", "reached"] {
        assert!(texts.as_array().unwrap().iter().any(|t| t == label), "{label} in {texts}");
    }
    let (_, weights) = get(&c, s.url(&format!("/v1/weights/{weights_id}"))).await;
    assert_eq!(download_rows(&browser, "a[download][href$='/log.csv']").await, weights["episodes"].as_u64().unwrap());
    browser.screenshot("weights").await;

    // The study: a plot per varied parameter, a heatmap cell per pair of values and method,
    // the cells and their paired tests.
    browser.visit(&s.url(&format!("/ui/studies/{study_id}"))).await;
    assert_eq!(browser.count("figure.study-plot").await, 2);
    let heat_cells = browser
        .eval("Array.from(document.querySelectorAll('figure.heatmap svg text')).filter(t => /\\.[0-9]%$/.test(t.textContent.trim())).length")
        .await;
    assert_eq!(heat_cells, json!(2 * 2 * 2), "2 x 2 values x 2 methods");
    assert_eq!(browser.count("table.cells tbody tr").await, 4);
    assert_eq!(browser.count("table.paired tbody tr").await, 4 * 2, "M-2 against seek, captured and reached");
    assert_eq!(download_rows(&browser, "a[download][href$='/cells.csv']").await, 4 * 2, "a row per cell and method");
    // The paired tests: p-values in plain notation with a Holm-adjusted column over the study's
    // tests, filtered by pair and outcome.
    let headers =
        browser.eval("Array.from(document.querySelectorAll('table.paired thead th')).map(t => t.textContent)").await;
    assert!(headers.as_array().unwrap().iter().any(|h| h == "Holm p"), "{headers}");
    let p_texts = browser
        .eval("Array.from(document.querySelectorAll('table.paired tbody tr')).map(r => r.children[6].textContent)")
        .await;
    assert!(p_texts.as_array().unwrap().iter().all(|p| !p.as_str().unwrap().contains('e')), "plain: {p_texts}");
    let pair = browser.eval("document.querySelector('select[name=pair] option:nth-child(2)').value").await;
    let pair = pair.as_str().unwrap().to_string();
    let query = format!(
        "pair={}&test_outcome=captured",
        url::form_urlencoded::byte_serialize(pair.as_bytes()).collect::<String>()
    );
    browser.visit(&s.url(&format!("/ui/studies/{study_id}?{query}"))).await;
    let rows = browser
        .eval("Array.from(document.querySelectorAll('table.paired tbody tr')).map(r => r.children[1].textContent + ' vs ' + r.children[2].textContent + ' ' + r.children[3].textContent)")
        .await;
    assert_eq!(rows.as_array().unwrap().len(), 4, "one test a cell: {rows}");
    assert!(rows.as_array().unwrap().iter().all(|r| r == &json!(format!("{pair} captured"))), "{rows}");
    let (_, api) = get(&c, s.url(&format!("/v1/studies/{study_id}"))).await;
    let holm: Vec<f64> = api["cells"]
        .as_array()
        .unwrap()
        .iter()
        .flat_map(|cell| cell["paired"].as_array().unwrap().iter().map(|t| t["p_holm"].as_f64().unwrap()))
        .collect();
    assert_eq!(holm.len(), 8, "every test has its Holm-adjusted p-value");

    // The console check can fail: a page answered 404 is an error in the browser's console.
    browser.client.goto(&s.url("/ui/evaluations/999")).await.unwrap();
    let errors = browser.console_errors().await;
    assert!(errors.iter().any(|e| e.contains("404")), "{errors:?}");

    // Unknown things are pages too, with the API's status.
    let r = exchange(c.get(s.url("/ui/evaluations/999"))).await;
    assert_eq!(r.status().as_u16(), 404);
    assert!(r.headers()["content-type"].to_str().unwrap().starts_with("text/html"));
    assert!(r.headers()["content-security-policy"].to_str().unwrap().contains("default-src 'none'"));
    browser.client.clone().close().await.unwrap();
}

/// The boxes (x0, y0, x1, y1, in page pixels) of what a figure's script selector finds.
async fn boxes(browser: &Browser, figure: &str, selector: &str) -> Vec<[f64; 4]> {
    let script = format!(
        "Array.from(document.querySelectorAll({})).map(e => {{ const r = e.getBoundingClientRect(); return [r.left, r.top, r.right, r.bottom]; }})",
        serde_json::to_string(&format!("{figure} {selector}")).unwrap()
    );
    let found = browser.eval(&script).await;
    found
        .as_array()
        .unwrap()
        .iter()
        .map(|b| {
            let v: Vec<f64> = b.as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
            [v[0], v[1], v[2], v[3]]
        })
        .collect()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_readme_study_renders_in_facets_with_method_colours_and_legends_beside_the_data() {
    let Some(browser) = Browser::start().await else { return };
    let dir = tempfile::tempdir().unwrap();
    let s = ServerProcess::start(&dir.path().join("pegq.db"), &["--workers", "2"], &[]);
    let c = client();
    // The README's study (three varied parameters, one of them categorical), on fewer games.
    let study = finished_job(
        &c,
        &s,
        "study",
        json!({"name": "readings", "episodes": 40, "seed": 7, "methods": ["m1", "m2", "m3", "seek"], "game": {"grid": 10},
               "vary": {"pursuers": [4, 5], "evader_speed": [0.9, 1.0], "pursuit": ["relay", "relay_intercept"]},
               "train": {"seeds": 1, "episodes": 200}}),
    )
    .await;
    let study_id = study["result"]["study_id"].as_i64().unwrap();
    browser.visit(&s.url(&format!("/ui/studies/{study_id}?pursuit=relay_intercept"))).await;
    // M-1 trained for each evader speed: a band per speed, labelled with it, apart in colour.
    let groups = browser
        .eval("Array.from(document.querySelectorAll('figure.training-bands svg text')).map(t => t.textContent.trim()).filter(t => t.startsWith('evader_speed'))")
        .await;
    assert_eq!(groups, json!(["evader_speed = 0.9", "evader_speed = 1"]));
    let fills = browser
        .eval("Array.from(new Set(Array.from(document.querySelectorAll('figure.training-bands svg polygon')).map(p => p.getAttribute('fill'))))")
        .await;
    assert_eq!(fills.as_array().unwrap().len(), 2, "{fills}");
    assert_eq!(browser.count("figure.study-plot").await, 3, "a plot per varied parameter");
    for param in ["evader_speed", "pursuers", "pursuit"] {
        let figure = format!("figure.study-plot[data-param='{param}']");
        let texts = browser
            .eval(&format!(
                "Array.from(document.querySelectorAll(\"{figure} svg text\")).map(t => t.textContent.trim())"
            ))
            .await;
        let texts: Vec<String> = texts.as_array().unwrap().iter().map(|t| t.as_str().unwrap().to_string()).collect();
        // Four facets: one per setting of the two other parameters.
        assert_eq!(texts.iter().filter(|t| t.contains(" = ") && t.contains(", ")).count(), 4, "{param}: {texts:?}");
        // Each method named once, in the legend.
        for m in ["m1", "m2", "m3", "seek"] {
            assert_eq!(texts.iter().filter(|t| *t == m).count(), 1, "{param}: {m} in {texts:?}");
        }
        match param {
            "pursuit" => {
                assert_eq!(texts.iter().filter(|t| *t == "relay").count(), 4, "category names as ticks");
                assert_eq!(texts.iter().filter(|t| *t == "relay_intercept").count(), 4);
            }
            "pursuers" => assert!(
                !texts.iter().any(|t| t.parse::<f64>().is_ok_and(|v| v.fract() != 0.0 && v > 3.0)),
                "integer ticks only: {texts:?}"
            ),
            _ => {}
        }
        // Every text at least 11 px as drawn, and the legend's box clear of every data line.
        let smallest =
            browser.eval(&format!("Math.min(...Array.from(document.querySelectorAll(\"{figure} svg text\")).map(t => parseFloat(getComputedStyle(t).fontSize)))")).await;
        assert!(smallest.as_f64().unwrap() >= 11.0, "{param}: {smallest}");
        let legend = boxes(&browser, &figure, "rect[stroke='#A0A0A0']").await;
        assert_eq!(legend.len(), 1, "one legend");
        let [lx0, ly0, lx1, ly1] = legend[0];
        for [x0, y0, x1, y1] in boxes(&browser, &figure, "polyline[stroke-width='2']").await {
            let inside = x0 >= lx0 - 0.5 && x1 <= lx1 + 0.5 && y0 >= ly0 - 0.5 && y1 <= ly1 + 0.5;
            let overlaps = x0 < lx1 && x1 > lx0 && y0 < ly1 && y1 > ly0;
            assert!(
                inside || !overlaps,
                "{param}: a line at {:?} crosses the legend {:?}",
                [x0, y0, x1, y1],
                legend[0]
            );
        }
    }
    // The same method in the same colour on every plot, and in the page's key.
    let colours = browser
        .eval("Array.from(new Set(Array.from(document.querySelectorAll('figure.study-plot polyline[stroke-width=\"2\"]')).map(p => p.getAttribute('stroke'))))")
        .await;
    assert_eq!(colours.as_array().unwrap().len(), 4, "four methods, four colours: {colours}");
    let key = browser
        .eval("Array.from(document.querySelectorAll('p.legend .swatch rect')).map(r => r.getAttribute('fill'))")
        .await;
    let mut key: Vec<String> = key.as_array().unwrap().iter().map(|c| c.as_str().unwrap().to_string()).collect();
    let mut drawn: Vec<String> = colours.as_array().unwrap().iter().map(|c| c.as_str().unwrap().to_string()).collect();
    key.sort();
    drawn.sort();
    assert_eq!(key, drawn);
    // The heatmap at the chosen pursuit law, which its selector shows.
    let heat_title = browser.eval("document.querySelector('figure.heatmap svg text').textContent").await;
    assert!(heat_title.as_str().unwrap().contains("pursuit = relay_intercept"), "{heat_title}");
    assert_eq!(
        browser.eval("document.querySelector('select[data-slice=pursuit]').value").await,
        json!("relay_intercept")
    );
    browser.screenshot("study").await;
    prints_render_in_chromium(&browser, &s, 4).await;

    // The weights page: log panels labelled with powers of ten only, integer episode ticks.
    let (_, list) = get(&c, s.url("/v1/weights")).await;
    let weights_id = list["weights"][0]["id"].as_i64().unwrap();
    browser.visit(&s.url(&format!("/ui/weights/{weights_id}"))).await;
    let texts =
        browser.eval("Array.from(document.querySelectorAll('#curve svg text')).map(t => t.textContent.trim())").await;
    let texts: Vec<String> = texts.as_array().unwrap().iter().map(|t| t.as_str().unwrap().to_string()).collect();
    let decades: Vec<&String> = texts.iter().filter(|t| t.starts_with("1e")).collect();
    assert!(decades.len() >= 4, "{texts:?}");
    for t in &decades {
        let v: f64 = t.parse().unwrap();
        assert_eq!(v.log10(), v.log10().round(), "{t} is a power of ten");
    }
    assert!(!texts.iter().any(|t| t.contains("9999") || t.ends_with('.')), "{texts:?}");
    let smallest = browser
        .eval("Math.min(...Array.from(document.querySelectorAll('#curve svg text')).map(t => parseFloat(getComputedStyle(t).fontSize)))")
        .await;
    assert!(smallest.as_f64().unwrap() >= 11.0, "{smallest}");
    prints_render_in_chromium(&browser, &s, 1).await;
    browser.client.clone().close().await.unwrap();
}

/// Every picture the page offers for print, opened in Chromium: the SVG at its stated
/// size, the PNG decoded at 300 dpi of it (3.125 pixels to the SVG's one) and inked, drawn
/// through a canvas. (pdfTeX reads the PDFs: tests/latex.rs.)
async fn prints_render_in_chromium(browser: &Browser, s: &ServerProcess, pictures: usize) {
    let links = browser
        .eval("Array.from(document.querySelectorAll('.downloads a, a.print')).map(a => a.getAttribute('href')).filter(h => h.includes('format=pdf'))")
        .await;
    let links: Vec<String> = links.as_array().unwrap().iter().map(|l| l.as_str().unwrap().to_string()).collect();
    assert!(links.len() >= pictures, "{pictures} pictures for print: {links:?}");
    for pdf in links {
        let svg = pdf.replace("&format=pdf", "").replace("?format=pdf", "");
        browser.client.goto(&s.url(&svg)).await.unwrap();
        let size = browser
            .eval("[document.documentElement.getAttribute('width'), document.documentElement.getAttribute('height')].map(Number)")
            .await;
        let (width, height) = (size[0].as_f64().unwrap(), size[1].as_f64().unwrap());
        assert!(width > 100.0 && height > 100.0, "{svg}: {size}");
        browser.client.goto(&s.url(&pdf.replace("format=pdf", "format=png"))).await.unwrap();
        let mut drawn = Value::Null;
        for _ in 0..100 {
            drawn = browser.eval(PNG_INK).await;
            if !drawn.is_null() {
                break;
            }
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
        let scale = 300.0 / 96.0;
        assert_eq!(drawn[0].as_f64(), Some((width * scale).round()), "{pdf} as PNG: {drawn}");
        assert_eq!(drawn[1].as_f64(), Some((height * scale).round()), "{pdf} as PNG: {drawn}");
        let ink = drawn[2].as_f64().unwrap();
        assert!(ink > 0.005 && ink < 0.9, "{pdf} as PNG: inked {ink}");
    }
    // A picture opened on its own names no icon, so Chromium asks for /favicon.ico, which the
    // server answers: these visits leave no error at all.
    let errors = browser.console_errors().await;
    assert!(errors.is_empty(), "{errors:#?}");
}

/// The decoded size of the page's one image and the share of its pixels that are not near white.
const PNG_INK: &str = "(() => { const i = document.images[0]; if (!i || !i.complete || !i.naturalWidth) return null; \
    const c = document.createElement('canvas'); c.width = i.naturalWidth; c.height = i.naturalHeight; \
    const g = c.getContext('2d'); g.drawImage(i, 0, 0); const d = g.getImageData(0, 0, c.width, c.height).data; \
    let ink = 0; for (let k = 0; k < d.length; k += 4) if (d[k] < 200 || d[k + 1] < 200 || d[k + 2] < 200) ink++; \
    return [i.naturalWidth, i.naturalHeight, ink / (d.length / 4)]; })()";
