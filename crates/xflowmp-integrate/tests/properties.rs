//! Property tests: on `x' = λx` one step of each method multiplies by its stability polynomial,
//! and Brownian increments telescope whatever the query order.

use proptest::prelude::*;
use xflowmp_integrate::prelude::*;
use xflowmp_integrate::solve_fixed;

proptest! {
    #[test]
    fn one_step_is_the_stability_polynomial(lam in -3.0f64..3.0, h in 0.01f64..0.5, x0 in -2.0f64..2.0) {
        let mut f = move |_s: f64, x: &[f64], dx: &mut [f64]| -> Result<(), FieldError> {
            dx[0] = lam * x[0];
            Ok(())
        };
        let z = lam * h;
        for (m, poly) in [
            (FixedMethod::Euler, 1.0 + z),
            (FixedMethod::Heun, 1.0 + z + z * z / 2.0),
            (FixedMethod::Rk4, 1.0 + z + z * z / 2.0 + z.powi(3) / 6.0 + z.powi(4) / 24.0),
        ] {
            let sol = solve_fixed(m, 1, &mut f, &[x0], (0.3, 0.3 + h), RunOptions::default()).unwrap();
            prop_assert!((sol.state[0] - poly * x0).abs() <= 1e-12 * (1.0 + x0.abs()), "{m:?}");
        }
    }

    #[test]
    fn brownian_increments_telescope(seed in 0u64..1000, mut ts in proptest::collection::vec(0.0f64..1.0, 3..8)) {
        // query in the given (random) order, then check W(c) − W(a) = (W(b) − W(a)) + (W(c) − W(b))
        let mut p = BrownianPath::<f64>::new(2, 0.0, seed);
        let mut v = [0.0; 2];
        for &t in &ts {
            p.value_at(t, &mut v).unwrap();
        }
        ts.sort_by(f64::total_cmp);
        let (a, b, c) = (ts[0], ts[ts.len() / 2], ts[ts.len() - 1]);
        let (mut ab, mut bc, mut ac) = ([0.0; 2], [0.0; 2], [0.0; 2]);
        p.increment(a, b, &mut ab).unwrap();
        p.increment(b, c, &mut bc).unwrap();
        p.increment(a, c, &mut ac).unwrap();
        for i in 0..2 {
            prop_assert!((ac[i] - ab[i] - bc[i]).abs() < 1e-12);
        }
        // values already drawn never change
        let mut again = [0.0; 2];
        p.value_at(ts[0], &mut v).unwrap();
        p.value_at(0.5 * (a + c), &mut again).unwrap();
        p.value_at(ts[0], &mut again).unwrap();
        prop_assert_eq!(v, again);
    }
}
