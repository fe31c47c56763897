use super::*;
use crate::sim::flight::Metrics;
use crate::sim::reference::SetPoint;
use gainsched_runtime::Status;

/// A circle scenario (parsed from TOML, as users write them).
pub(crate) fn scenario(name: &str) -> Scenario {
    let text = format!(
        "name = \"{name}\"\ndescription = \"a <small> circle & more\"\nduration = 1.0\n\
         [reference]\nkind = \"circle\"\nradius = 0.05\nspeed = 0.2\ncenter = [0.0, 0.0, 0.0]\nramp = 0.0\n"
    );
    Scenario::parse(Path::new("s.toml"), &text).unwrap()
}

pub(crate) fn metrics() -> Metrics {
    Metrics {
        rms_position: 1e-3,
        max_position: 2e-3,
        rms_xy: 1e-3,
        max_tilt_deg: 5.0,
        max_abs_phi_deg: 3.0,
        max_abs_theta_deg: 4.0,
        time_beyond_state_limit: 0.0,
        max_state_limit_excess: None,
        limit_active_share: 0.0,
        violations_before_projection: 0,
        max_violation_before_projection: 0.0,
        violations_sent: 0,
        fallbacks: 0,
        clamped_share: 0.0,
        settled: true,
        settling_time: Some(0.5),
        final_error: 1e-4,
        peak_acceleration_g: 0.3,
        mean_iterations: 0.0,
    }
}

/// A synthetic flight around a 5 cm circle, lagging by `lag` s.
pub(crate) fn flight(kind: ControllerKind, lag: f64, n: usize) -> Flight {
    let records = (0..n)
        .map(|k| {
            let t = k as f64 * 1e-3;
            let w = 4.0;
            let circle = |t: f64| [0.05 * (w * t).cos(), 0.05 * (w * t).sin(), 0.0];
            let mut x = [0.0; 12];
            let p = circle(t - lag);
            x[..3].copy_from_slice(&p);
            x[idx::PHI] = 0.05 * (w * t).sin();
            x[idx::THETA] = -0.05 * (w * t).cos();
            let a = 130.0 + 5.0 * (w * t).sin();
            let da = 20.0 * (3.0 * w * t).sin();
            let vo = 110.0 * (w * t).cos();
            Record {
                t,
                x,
                reference: SetPoint {
                    position: circle(t),
                    velocity: [0.0; 3],
                    acceleration: [0.0; 3],
                },
                sigma: [0.0; 10],
                sigma_ref: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.04, -0.04, 0.0, 0.0],
                u: [a, da, vo],
                raw: [a, da, vo],
                status: Status::EMPTY,
                iterations: 0,
                force: [0.0; 3],
            }
        })
        .collect();
    Flight {
        controller: kind,
        rate_hz: 1000.0,
        records,
        metrics: metrics(),
    }
}

/// RoboFly's limits: `0 <= A <= 250`, `A +- dA +- Vo <= 250`.
pub(crate) fn limits() -> Limits {
    let mut g = vec![[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]];
    let mut h = vec![250.0, 0.0];
    for s1 in [1.0, -1.0] {
        for s2 in [1.0, -1.0] {
            g.push([1.0, s1, s2]);
            h.push(250.0);
        }
    }
    Limits { g, h }
}

fn names() -> Vec<String> {
    ["A", "dA", "Vo"].map(String::from).to_vec()
}

fn temp_dir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("gainsched-plot-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// Decodes a PNG: `(width, height, RGB bytes)`.
pub(crate) fn decode(bytes: &[u8]) -> (u32, u32, Vec<u8>) {
    let mut reader = png::Decoder::new(std::io::Cursor::new(bytes))
        .read_info()
        .unwrap();
    let mut buf = vec![0; reader.output_buffer_size().unwrap()];
    let info = reader.next_frame(&mut buf).unwrap();
    assert_eq!(info.color_type, png::ColorType::Rgb);
    buf.truncate(info.buffer_size());
    (info.width, info.height, buf)
}

fn flights() -> Vec<Flight> {
    vec![
        flight(ControllerKind::HoverLqr, 0.05, 1000),
        flight(ControllerKind::MpcAdmm, 0.01, 1000),
    ]
}

#[test]
fn writes_three_decodable_pngs_with_the_controllers_colours() {
    let dir = temp_dir("ok");
    let paths = write_plots(&dir, &scenario("loop"), &flights(), &limits(), &names()).unwrap();
    let files: Vec<String> = paths
        .iter()
        .map(|p| p.file_name().unwrap().to_string_lossy().into_owned())
        .collect();
    assert_eq!(
        files,
        ["loop-xy.png", "loop-position.png", "loop-inputs.png"]
    );
    for p in &paths {
        let bytes = std::fs::read(p).unwrap();
        assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "{}", p.display());
        let (w, h, rgb) = decode(&bytes);
        assert_eq!((w, h), (WIDTH, HEIGHT));
        // both controllers' colours are drawn, and text (dark pixels)
        let has = |c: RGBColor| rgb.chunks(3).any(|px| px == [c.0, c.1, c.2]);
        assert!(
            has(controller_color(ControllerKind::HoverLqr)),
            "{}",
            p.display()
        );
        assert!(
            has(controller_color(ControllerKind::MpcAdmm)),
            "{}",
            p.display()
        );
        assert!(
            !has(controller_color(ControllerKind::MpcClarabel)),
            "{}",
            p.display()
        );
        let dark = rgb
            .chunks(3)
            .filter(|px| px.iter().all(|v| *v < 60))
            .count();
        assert!(dark > 2000, "{}: {dark} dark pixels: no text?", p.display());
    }
    // no temporary files are left behind
    let left: Vec<_> = std::fs::read_dir(&dir).unwrap().collect();
    assert_eq!(left.len(), 3);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn output_is_deterministic() {
    let s = scenario("det");
    let a = render_plots(&s, &flights(), &limits(), &names()).unwrap();
    let b = render_plots(&s, &flights(), &limits(), &names()).unwrap();
    assert_eq!(a, b);
    // and depends on the data
    let mut other = flights();
    other[0].records[500].u[0] = 250.0;
    let c = render_plots(&s, &other, &limits(), &names()).unwrap();
    assert_eq!(a[0], c[0]);
    assert_ne!(a[2], c[2]);
}

#[test]
fn an_unwritable_directory_is_a_clean_error_naming_the_path() {
    let dir = temp_dir("bad");
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("plain-file");
    std::fs::write(&file, b"x").unwrap();
    let target = file.join("plots");
    let e = write_plots(&target, &scenario("w"), &flights(), &limits(), &names()).unwrap_err();
    let msg = e.to_string();
    assert!(matches!(e, PlotError::Write { .. }), "{msg}");
    assert!(msg.contains(&target.display().to_string()), "{msg}");
    assert!(!msg.contains('\n'), "{msg}");
    // a directory in place of the file itself
    let e = write_atomic(&dir, b"x").unwrap_err();
    assert!(e.to_string().contains("cannot write"), "{e}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn no_records_is_an_error_and_non_finite_values_are_skipped() {
    let mut empty = flight(ControllerKind::HoverLqr, 0.0, 0);
    empty.records.clear();
    let e = render_plots(&scenario("e"), &[empty], &limits(), &names()).unwrap_err();
    assert!(
        e.to_string().starts_with("e-xy.png: nothing to plot"),
        "{e}"
    );
    let mut f = flight(ControllerKind::ScheduledLqr, 0.0, 200);
    f.records[10].x[0] = f64::NAN;
    f.records[11].u[1] = f64::INFINITY;
    let none = Limits {
        g: vec![],
        h: vec![],
    };
    let out = render_plots(&scenario("n"), &[f], &none, &[]).unwrap();
    assert_eq!(out.len(), 3);
}

#[test]
fn decimation_keeps_extremes_and_ranges_are_padded() {
    let mut p: Vec<(f64, f64)> = (0..10_000).map(|i| (i as f64, 0.0)).collect();
    p[4321].1 = 7.0;
    p[777].1 = -3.0;
    let d = decimate(&p, 100);
    assert!(d.len() <= 102, "{}", d.len());
    assert!(d.contains(&(4321.0, 7.0)) && d.contains(&(777.0, -3.0)));
    assert!(d.windows(2).all(|w| w[0].0 <= w[1].0));
    let (lo, hi) = padded_range([1.0, 1.0, f64::NAN], 2.0);
    assert!((lo - (1.0 - 1.05)).abs() < 1e-12 && (hi - 2.05).abs() < 1e-12);
    assert_eq!(padded_range([f64::NAN], 1.0), (-1.0, 1.0));
    assert_eq!(coupled_slack(&limits(), &[130.0, 10.0, 100.0]), Some(10.0));
    assert_eq!(box_bounds(&limits()), vec![(0, 250.0), (0, -0.0)]);
}
