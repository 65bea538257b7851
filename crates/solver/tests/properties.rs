//! Property tests of the model: model 2 inverts model 1, and the cross terms and the
//! non-orthogonality angles convert into each other.

use nalgebra::{Matrix3, Vector3};
use proptest::prelude::*;
use trical_solver::{Coefficients, NonOrthogonality};

fn block() -> impl Strategy<Value = Coefficients> {
    (
        [-1.0f64..1.0, -1.0f64..1.0, -1.0f64..1.0],
        [0.5f64..2.0, 0.5f64..2.0, 0.5f64..2.0],
        [
            -3e-3f64..3e-3,
            -3e-3f64..3e-3,
            -3e-3f64..3e-3,
            -3e-3f64..3e-3,
            -3e-3f64..3e-3,
            -3e-3f64..3e-3,
        ],
    )
        .prop_map(|(u0, scale, cross)| {
            Coefficients::new(
                u0,
                [
                    [scale[0], cross[0], cross[1]],
                    [cross[2], scale[1], cross[3]],
                    [cross[4], cross[5], scale[2]],
                ],
            )
        })
}

proptest! {
    #[test]
    fn model_2_inverts_model_1(c in block(), a in [-10.0f64..10.0, -10.0f64..10.0, -10.0f64..10.0]) {
        let a = Vector3::from(a);
        let back = c.acceleration(&c.voltages(&a)).unwrap();
        prop_assert!((back - a).norm() < 1e-12 * (1.0 + a.norm()));
    }

    #[test]
    fn cross_terms_and_angles_round_trip(c in block()) {
        let angles = c.non_orthogonality();
        let diagonal = c.k_v_per_g.diagonal();
        let k = angles.cross_terms(&diagonal);
        prop_assert!((k - c.k_v_per_g).norm() < 1e-15);
    }

    #[test]
    fn angles_to_cross_terms_and_back(theta in [-1e-3f64..1e-3, -1e-3f64..1e-3, -1e-3f64..1e-3, -1e-3f64..1e-3, -1e-3f64..1e-3, -1e-3f64..1e-3],
                                      scale in [0.5f64..2.0, 0.5f64..2.0, 0.5f64..2.0]) {
        let t = Matrix3::new(0.0, theta[0], theta[1], theta[2], 0.0, theta[3], theta[4], theta[5], 0.0);
        let angles = NonOrthogonality { theta_rad: t };
        let k = angles.cross_terms(&Vector3::from(scale));
        let back = NonOrthogonality::from_k(&k);
        prop_assert!((back.theta_rad - t).norm() < 1e-15);
    }
}
