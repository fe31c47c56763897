use super::*;

fn parse(text: &str) -> Result<Scenario, ScenarioError> {
    Scenario::parse(Path::new("s.toml"), text)
}

#[test]
fn minimal_hold_uses_the_defaults() {
    let s = parse("name = \"h\"\nduration = 2.0\nreference = { kind = \"hold\" }\n").unwrap();
    assert_eq!(s.controllers, ControllerKind::DEFAULT.to_vec());
    assert_eq!(s.realism, Realism::default());
    assert_eq!(s.step, 1e-4);
    assert_eq!(s.reference, Reference::Hold { position: [0.0; 3] });
}

#[test]
fn errors_name_file_line_and_column() {
    let e = parse("name = \"h\"\nduration = -2.0\nreference = { kind = \"hold\" }\n").unwrap_err();
    assert_eq!((e.line, e.column), (2, 12), "{e}");
    assert!(e.to_string().starts_with("s.toml:2:12: duration"), "{e}");
    let e = parse("name = \"h\"\nduration = 2.0\nreference = { kind = \"loop\" }\n").unwrap_err();
    assert_eq!(e.line, 3, "{e}");
    let e = parse(
        "name = \"h\"\nduration = 2.0\ncontrollers = [\"lqr\"]\nreference = { kind = \"hold\" }\n",
    )
    .unwrap_err();
    assert!(e.to_string().contains("unknown controller 'lqr'"), "{e}");
    assert_eq!((e.line, e.column), (3, 16), "{e}");
    let e = parse(
        "name = \"h\"\nduration = 2.0\nreference = { kind = \"hold\" }\n[realism]\nmocap_rate = 1\n",
    )
    .unwrap_err();
    assert_eq!(e.line, 5, "{e}");
}

#[test]
fn units_are_converted_to_si() {
    let s = parse(
        "name = \"d\"\nduration = 2.0\n[start]\nattitude = [0.0, 10.0, 0.0]\n\
         [reference]\nkind = \"dash\"\nspeed = 0.5\nmax_tilt = 30.0\nhold = 0.5\ndirection = [0.0, 2.0]\n\
         [realism]\ntilt = [1.0, 0.0]\nmocap = { rate = 240.0, attitude_noise = 0.5 }\n",
    )
    .unwrap();
    assert!((s.start.attitude[1] - 10.0 * DEG).abs() < 1e-15);
    let Reference::Dash {
        max_tilt,
        direction,
        ..
    } = s.reference
    else {
        panic!()
    };
    assert!((max_tilt - 30.0 * DEG).abs() < 1e-15);
    assert_eq!(direction, [0.0, 1.0]);
    assert!((s.realism.tilt[0] - DEG).abs() < 1e-15);
    assert!((s.realism.mocap.unwrap().attitude_noise - 0.5 * DEG).abs() < 1e-15);
}
