//! Property test: writing readings and parsing them back gives the same readings.

use proptest::prelude::*;
use trical_solver::{Mounting, Reading, StopSettling};

fn finite() -> impl Strategy<Value = f64> {
    prop_oneof![-1e3f64..1e3, -1e-3f64..1e-3, Just(0.0)]
}

fn reading() -> impl Strategy<Value = Reading> {
    (
        prop_oneof![Just(Mounting::M1), Just(Mounting::M2), Just(Mounting::M3)],
        1u32..10,
        1u32..10,
        0f64..360.0,
        proptest::option::of(0f64..360.0),
        [finite(), finite(), finite()],
        proptest::option::of([1e-9f64..1e-3, 1e-9f64..1e-3, 1e-9f64..1e-3]),
        1u32..1000,
        proptest::option::of(-40f64..80.0),
        proptest::option::of("[0-9T:Z, \"-]{0,24}"),
        proptest::option::of((0f64..1e3, [finite(), finite(), finite()], any::<bool>())),
    )
        .prop_map(
            |(
                mounting,
                pass,
                position,
                phi_set_deg,
                phi_read_deg,
                u_v,
                std_v,
                n_samples,
                temperature_c,
                time_utc,
                settling,
            )| Reading {
                mounting,
                pass,
                position,
                phi_set_deg,
                phi_read_deg,
                u_v,
                std_v,
                n_samples,
                temperature_c,
                // The parser trims cells and reads an empty one as absent.
                time_utc: time_utc
                    .map(|t| t.trim().to_string())
                    .filter(|t| !t.is_empty()),
                settling: settling.map(|(settle_s, residual_v, settled)| StopSettling {
                    settle_s,
                    residual_v,
                    settled,
                }),
            },
        )
}

proptest! {
    #[test]
    fn write_then_parse_is_identity(readings in proptest::collection::vec(reading(), 1..20)) {
        let mut bytes = Vec::new();
        trical_readings::write(&mut bytes, &readings).unwrap();
        let back = trical_readings::parse(bytes.as_slice()).unwrap();
        prop_assert_eq!(back.readings, readings);
    }

    #[test]
    fn arbitrary_text_never_panics(text in "\\PC{0,400}") {
        let _ = trical_readings::parse(text.as_bytes());
    }
}
