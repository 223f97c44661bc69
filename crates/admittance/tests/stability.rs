//! The stability analysis against independent references: closed-form Routh conditions,
//! polynomial roots (companion-matrix eigenvalues), numpy goldens and the frequency response
//! evaluated as a plain complex product.

use nalgebra::Complex;
use peghole_admittance::stability::{
    self, LoopParams, Model, Polynomial, RouthArray, StabilityError, characteristic_polynomial,
    k_env_max, margins, open_loop,
};
use proptest::prelude::*;

fn example() -> LoopParams {
    LoopParams::new(1.0, 160.0, 2e4, 0.03, 0.008, 0.01).unwrap()
}

#[test]
fn k_env_max_matches_the_closed_form_routh_condition() {
    // Spring, no delay, no filter: M T_R s³ + (M + B T_R) s² + B s + K is stable iff
    // (M + B T_R) B > M T_R K, i.e. K < B (M + B T_R) / (M T_R).
    for (m, b, t_r) in [(1.0, 160.0, 0.03), (0.1, 6.0, 0.01), (5.0, 50.0, 0.2)] {
        let p = LoopParams::new(m, b, 1.0, t_r, 0.0, 0.0).unwrap();
        let exact = b * (m + b * t_r) / (m * t_r);
        let k = k_env_max(Model::Spring, &p).unwrap();
        assert!((k - exact).abs() <= 1e-5 * exact, "{k} vs {exact}");
    }
}

#[test]
fn k_env_max_matches_numpy_root_bisection() {
    // numpy: bisection on max(np.roots(p).real) < 0 → 8377.985 (spring), 933.2218 (paper).
    let k = k_env_max(Model::Spring, &example()).unwrap();
    assert!((k - 8377.985).abs() < 1e-3 * 8377.985, "{k}");
    let k = k_env_max(Model::Paper, &example()).unwrap();
    assert!((k - 933.2218).abs() < 1e-3 * 933.2218, "{k}");
}

#[test]
fn k_env_max_is_the_boundary_of_the_root_verdict() {
    // Independent of Routh: just below the limit every root is in the LHP, just above one pair
    // has crossed. 1e-4 either side is wider than the bisection's 1e-6 width.
    for model in [Model::Spring, Model::Paper] {
        let p = example();
        let k = k_env_max(model, &p).unwrap();
        let max_re = |k: f64| {
            let q = LoopParams::new(p.m, p.b, k, p.t_r, p.t_d, p.t_f).unwrap();
            characteristic_polynomial(model, &q)
                .roots()
                .iter()
                .map(|r| r.re)
                .fold(f64::NEG_INFINITY, f64::max)
        };
        assert!(max_re(k * (1.0 - 1e-4)) < 0.0, "{model}");
        assert!(max_re(k * (1.0 + 1e-4)) > 0.0, "{model}");
    }
}

#[test]
fn low_order_loops_are_stable_for_every_stiffness() {
    let p = LoopParams::new(1.0, 160.0, 1e9, 0.0, 0.0, 0.0).unwrap();
    assert_eq!(k_env_max(Model::Spring, &p), None);
    assert_eq!(k_env_max(Model::Paper, &p), None);
    assert!(RouthArray::new(&characteristic_polynomial(Model::Spring, &p)).is_stable());
}

#[test]
fn example_has_two_rhp_roots_by_routh_and_by_eigenvalues() {
    let poly = characteristic_polynomial(Model::Spring, &example());
    // s(s + 160)(0.03 s + 1)(0.008 s + 1)(0.01 s + 1) + 2e4, expanded by hand.
    let expected = [2.4e-6, 1.004e-3, 0.1472, 8.68, 160.0, 2e4];
    for (c, e) in poly.coeffs().iter().zip(expected) {
        assert!((c - e).abs() <= 1e-12 * e, "{c} vs {e}");
    }
    let routh = RouthArray::new(&poly);
    assert_eq!(routh.sign_changes, 2);
    assert!(!routh.is_stable());
    let rhp = poly.roots().iter().filter(|r| r.re > 0.0).count();
    assert_eq!(rhp, 2);
    // numpy: 9.4294 ± 44.8229j.
    assert!(
        poly.roots()
            .iter()
            .any(|r| (r.re - 9.4294).abs() < 1e-3 && (r.im.abs() - 44.8229).abs() < 1e-3)
    );
}

#[test]
fn open_loop_matches_the_complex_product() {
    let p = example();
    for model in [Model::Spring, Model::Paper] {
        for w in [0.1, 3.0, 33.0, 54.0, 400.0, 9000.0] {
            let s = Complex::new(0.0, w);
            let one = Complex::new(1.0, 0.0);
            let mut den = (s * p.m + p.b) * (s * p.t_r + one) * (s * p.t_f + one);
            if model == Model::Spring {
                den *= s;
            }
            let l = Complex::from_polar(p.k_env, -w * p.t_d) / den;
            let (mag, phase) = open_loop(model, &p, w);
            assert!((mag - l.norm()).abs() <= 1e-12 * l.norm());
            // Same angle modulo 2π.
            let d = (phase - l.arg()).rem_euclid(std::f64::consts::TAU);
            assert!(d.min(std::f64::consts::TAU - d) < 1e-12, "{model} ω={w}");
        }
    }
}

#[test]
fn margins_match_numpy_and_their_own_definitions() {
    let p = example();
    let m = margins(Model::Spring, &p);
    // numpy grid (relative spacing 7e-5): GM −7.9229 dB at 33.112 rad/s; PM −40.690° at 54.359.
    let gm = m.gain_margin_db.unwrap();
    let pm = m.phase_margin_deg.unwrap();
    let wc = m.crossover_rad_s.unwrap();
    let w180 = m.phase_crossover_rad_s.unwrap();
    assert!((gm + 7.9229).abs() < 2e-3 * 7.9229, "{gm}");
    assert!((pm + 40.690).abs() < 1e-3 * 40.69, "{pm}");
    assert!((wc - 54.3588).abs() < 1e-3 * 54.3588);
    assert!((w180 - 33.1123).abs() < 1e-3 * 33.1123);
    // Definitions: |L(ω_c)| = 1, arg L(ω₁₈₀) = −π.
    assert!((open_loop(Model::Spring, &p, wc).0 - 1.0).abs() < 1e-12);
    assert!((open_loop(Model::Spring, &p, w180).1 + std::f64::consts::PI).abs() < 1e-12);
    assert!(!m.is_stable());
}

#[test]
fn without_delay_the_exact_and_polynomial_limits_coincide() {
    // With T_d = 0 the polynomial is exact, so K_env·10^{GM/20} (frequency response) and the
    // Routh bisection must agree: two independent routes to the same boundary.
    for model in [Model::Spring, Model::Paper] {
        let p = LoopParams::new(1.0, 160.0, 2e3, 0.03, 0.0, 0.01).unwrap();
        let report = stability::analyze(model, &p);
        let from_gm = report.k_env_max_exact_delay.unwrap();
        let from_routh = report.k_env_max.unwrap();
        assert!(
            (from_gm - from_routh).abs() < 1e-5 * from_routh,
            "{model}: {from_gm} vs {from_routh}"
        );
    }
}

#[test]
fn at_the_gain_margin_limit_both_margins_vanish() {
    let p = example();
    let gm = margins(Model::Spring, &p).gain_margin_db.unwrap();
    let k_limit = p.k_env * 10f64.powf(gm / 20.0);
    let at = LoopParams::new(p.m, p.b, k_limit, p.t_r, p.t_d, p.t_f).unwrap();
    let m = margins(Model::Spring, &at);
    assert!(m.gain_margin_db.unwrap().abs() < 1e-9);
    assert!(m.phase_margin_deg.unwrap().abs() < 1e-6);
}

#[test]
fn paper_model_without_gain_crossover_has_infinite_phase_margin() {
    // |L(0)| = K/B < 1: the loop gain never reaches 1.
    let p = LoopParams::new(1.0, 160.0, 100.0, 0.03, 0.008, 0.01).unwrap();
    let m = margins(Model::Paper, &p);
    assert_eq!(m.phase_margin_deg, None);
    assert_eq!(m.crossover_rad_s, None);
    assert!(m.gain_margin_db.unwrap() > 0.0 && m.is_stable());
}

#[test]
fn steady_state_errors() {
    let p = example();
    assert_eq!(stability::steady_state_error(Model::Spring, &p), 0.0);
    assert!((stability::steady_state_error(Model::Paper, &p) - 160.0 / 20160.0).abs() < 1e-15);
}

#[test]
fn b_range_edge_has_exactly_45_degrees() {
    let p = example();
    let ranges = stability::b_range_for_phase_margin(Model::Spring, &p, 45.0);
    assert_eq!(ranges.len(), 1);
    assert_eq!(ranges[0].b_max, None);
    let b_min = ranges[0].b_min.unwrap();
    let pm = |b: f64| {
        let q = LoopParams::new(p.m, b, p.k_env, p.t_r, p.t_d, p.t_f).unwrap();
        margins(Model::Spring, &q).phase_margin_deg.unwrap()
    };
    assert!((pm(b_min) - 45.0).abs() < 1e-5, "{}", pm(b_min));
    assert!(pm(b_min * 0.99) < 45.0 && pm(b_min * 1.01) > 45.0);
    // And far above: PM → 90° as B → ∞.
    assert!(pm(1e8) > 89.0);
}

#[test]
fn invalid_parameters_and_models_are_named() {
    let e = LoopParams::new(-1.0, 1.0, 1.0, 0.0, 0.0, 0.0).unwrap_err();
    assert_eq!(
        e,
        StabilityError::InvalidParameter {
            name: "m",
            value: -1.0,
            expected: "finite and > 0"
        }
    );
    assert!(LoopParams::new(1.0, 1.0, 0.0, 0.0, 0.0, 0.0).is_err());
    assert!(LoopParams::new(1.0, 1.0, 1.0, -0.1, 0.0, 0.0).is_err());
    assert!(LoopParams::new(1.0, 1.0, 1.0, 0.0, f64::NAN, 0.0).is_err());
    assert!(LoopParams::new(1.0, 1.0, 1.0, 0.0, 0.0, f64::INFINITY).is_err());
    assert_eq!("paper".parse::<Model>().unwrap(), Model::Paper);
    let e = "damper".parse::<Model>().unwrap_err();
    assert!(e.to_string().contains("damper"));
}

proptest! {
    /// The Routh count of right-half-plane roots equals the eigenvalue count, for random loops
    /// away from the stability boundary (where either method could round either way).
    #[test]
    fn routh_count_matches_eigenvalues(
        m in 0.01f64..10.0, b in 1.0f64..5000.0, k in 1.0f64..1e6,
        t_r in 0.0f64..0.1, t_d in 0.0f64..0.05, t_f in 0.0f64..0.05,
        paper in proptest::bool::ANY,
    ) {
        let model = if paper { Model::Paper } else { Model::Spring };
        let p = LoopParams::new(m, b, k, t_r, t_d, t_f).unwrap();
        let poly = characteristic_polynomial(model, &p);
        let roots = poly.roots();
        let near_axis = roots.iter().any(|r| r.re.abs() < 1e-6 * r.norm().max(1.0));
        prop_assume!(!near_axis);
        let rhp = roots.iter().filter(|r| r.re > 0.0).count();
        let routh = RouthArray::new(&poly);
        prop_assert_eq!(routh.sign_changes, rhp);
        prop_assert_eq!(routh.is_stable(), rhp == 0);
    }

    /// Polynomial roots satisfy p(r) ≈ 0 relative to the size of the terms.
    #[test]
    fn roots_are_roots(c in proptest::collection::vec(0.1f64..10.0, 2..7)) {
        let poly = Polynomial::new(&c);
        for r in poly.roots() {
            let scale: f64 = c.iter().enumerate()
                .map(|(i, a)| a * r.norm().powi((c.len() - 1 - i) as i32))
                .sum();
            prop_assert!(poly.eval(r).norm() <= 1e-8 * scale, "{r}");
        }
    }
}
