use super::*;
use crate::sim::plot::tests::{decode, flight, limits, scenario};
use crate::sim::scenario::ControllerKind;
use crate::spec::Spec;

fn spec(text: &str) -> Spec {
    Spec::parse(Path::new("test.toml"), text).unwrap()
}

const GRID: &str = r#"
name = "robofly_small"
rate = 1000.0
[model]
kind = "robofly"
[weights]
state_units = "si"
input_units = "si"
Q = { diag = [0.02, 0.02, 0.01, 0.1, 0.1, 0.1, 1.0, 1.0, 4.0, 4.0] }
R = { diag = [2.0, 1.0, 1.0] }
[[axes]]
variable = "u"
breakpoints = [-0.25, 0.0, 0.25]
unit = "m/s"
[[axes]]
variable = "theta"
breakpoints = [-10.0, 0.0, 10.0]
unit = "deg"
[trim]
free = ["A", "dA", "Vo"]
targets = ["w", "p", "q"]
initial = { A = 120.0 }
[constraints]
box = { A = [0.0, 250.0] }
linear = [{ G = [[1, 1, 1], [1, 1, -1], [1, -1, 1], [1, -1, -1]], h = [250, 250, 250, 250] }]
"#;

fn images(html: &str) -> Vec<Vec<u8>> {
    html.split("src=\"data:image/png;base64,")
        .skip(1)
        .map(|s| unbase64(&s[..s.find('"').unwrap()]))
        .collect()
}

fn unbase64(s: &str) -> Vec<u8> {
    const T: &[u8] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut bits = 0u32;
    let mut n = 0;
    let mut out = vec![];
    for c in s.bytes().filter(|c| *c != b'=') {
        bits = (bits << 6) | T.iter().position(|t| *t == c).unwrap() as u32;
        n += 6;
        if n >= 8 {
            n -= 8;
            out.push((bits >> n) as u8);
        }
    }
    out
}

#[test]
fn base64_and_escape_follow_the_standards() {
    assert_eq!(base64(b""), "");
    assert_eq!(base64(b"f"), "Zg==");
    assert_eq!(base64(b"fo"), "Zm8=");
    assert_eq!(base64(b"foo"), "Zm9v");
    assert_eq!(base64(b"foobar"), "Zm9vYmFy");
    assert_eq!(unbase64(&base64(&[0, 255, 7, 9, 200])), [0, 255, 7, 9, 200]);
    assert_eq!(
        escape("<a href=\"x\">'&'</a>"),
        "&lt;a href=&quot;x&quot;&gt;&#39;&amp;&#39;&lt;/a&gt;"
    );
    assert_eq!(num(0.000123456, 3), "1.23e-4");
    assert_eq!(num(129.1937, 4), "129.2");
    assert_eq!(num(0.25, 4), "0.2500");
    assert_eq!(num(-2.0, 1), "-2");
    assert_eq!(short(-10.000000000000002), "-10");
    assert_eq!(short(-1e-12), "0");
    assert_eq!(short(0.125), "0.125");
}

#[test]
fn the_report_has_every_section_embeds_valid_pngs_and_escapes_text() {
    let sim = Simulation::new(spec(GRID), None).unwrap();
    let s = scenario("circle");
    let flights = vec![
        flight(ControllerKind::HoverLqr, 0.05, 600),
        flight(ControllerKind::ScheduledLqr, 0.01, 600),
    ];
    let input = ReportInput {
        sim: &sim,
        scenarios: vec![(&s, &flights)],
    };
    let page = html(&input);
    for needle in [
        "<h2 id=\"spec\">Spec</h2>",
        "<h2 id=\"grid\">Grid</h2>",
        "Midpoint stability check",
        "All 4 cell midpoints are stable",
        "<h2 id=\"sizes\">Tables</h2>",
        "<h2 id=\"scenario-0\">Scenario: circle</h2>",
        "<th>hover-lqr</th><th>scheduled-lqr</th>",
        "RMS position error (mm)",
        "-10, 0, 10",
        "robofly_small",
        &sim.spec.sha256,
    ] {
        assert!(page.contains(needle), "missing {needle}");
    }
    // the scenario's description is escaped, nothing external is loaded
    assert!(page.contains("a &lt;small&gt; circle &amp; more"));
    assert!(!page.contains("<small> circle"));
    assert!(!page.contains("http://") && !page.contains("https://"));
    assert!(!page.contains("<script") && !page.contains("picture unavailable"));
    assert!(!page.contains("id=\"mpc\""), "no [mpc] section in the spec");
    // 2 grid pictures + 3 per scenario, all decodable
    let pngs = images(&page);
    assert_eq!(pngs.len(), 5);
    for (k, png) in pngs.iter().enumerate() {
        let (w, h, _) = decode(png);
        assert_eq!(w, plot::WIDTH, "picture {k}");
        assert!(h == plot::HEIGHT || h == 600, "picture {k}: {h}");
    }
    // deterministic, and written atomically as the only file
    assert_eq!(page, html(&input));
    let dir = std::env::temp_dir().join(format!("gainsched-report-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let path = write_report(&dir, &input).unwrap();
    assert_eq!(path, dir.join("report.html"));
    assert_eq!(std::fs::read_to_string(&path).unwrap(), page);
    assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 1);
    // a file where the directory should be: a one-line error naming it
    let bad = path.join("sub");
    let e = write_report(&bad, &input).unwrap_err();
    assert!(e.to_string().starts_with(&bad.display().to_string()), "{e}");
    std::fs::remove_dir_all(&dir).unwrap();
    // without flight records: strict writing fails, the page says why
    let mut none = flights.clone();
    for f in &mut none {
        f.records.clear();
    }
    let input = ReportInput {
        sim: &sim,
        scenarios: vec![(&s, &none)],
    };
    assert!(html(&input).contains("picture unavailable: circle-xy.png: nothing to plot"));
    assert!(matches!(
        write_report(&dir, &input),
        Err(PlotError::Empty { .. })
    ));
    let _ = limits();
}

#[test]
fn one_axis_grids_and_cell_edges() {
    assert_eq!(edges(&[0.0, 1.0, 3.0]), [-0.5, 0.5, 2.0, 4.0]);
    assert_eq!(edges(&[2.0]), [1.5, 2.5]);
    assert_eq!(
        (tick(-0.00001), tick(0.25), tick(-30.0)),
        ("0".into(), "0.25".into(), "-30".into())
    );
    assert_eq!(viridis(0.0), RGBColor(68, 1, 84));
    assert_eq!(viridis(1.0), RGBColor(253, 231, 37));
    assert_eq!(viridis(f64::NAN), viridis(0.0));
    let text = GRID.replace(
        "[[axes]]\nvariable = \"theta\"\nbreakpoints = [-10.0, 0.0, 10.0]\nunit = \"deg\"\n",
        "",
    );
    let sim = Simulation::new(spec(&text), None).unwrap();
    assert_eq!(sim.spec.axes.len(), 1);
    let page = html(&ReportInput {
        sim: &sim,
        scenarios: vec![],
    });
    assert_eq!(images(&page).len(), 2);
    assert!(page.contains("All 2 cell midpoints are stable"), "{page}");
}
