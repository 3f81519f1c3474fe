//! Chassis presets modelled on the paper's robots (section IV).

use nalgebra::Vector2;

use super::model::{ChassisModel, DriveKind, Footprint};
use crate::math::{BodyInertia, Motor, Wheel, WheelKind, WheelSpeedGains};

/// Preset names accepted by [`preset`].
pub const PRESET_NAMES: [&str; 2] = ["amigobot", "omnibot"];

/// The preset called `name`, or `None`.
pub fn preset(name: &str) -> Option<ChassisModel> {
    match name {
        "amigobot" => Some(amigobot()),
        "omnibot" => Some(omnibot()),
        _ => None,
    }
}

/// Distance from the AmigoBot's drive axle back to its rear caster, m (estimate: the
/// caster sits near the back of the 0.33 m body, the axle near its middle).
pub const AMIGOBOT_CASTER_BEHIND_AXLE_M: f64 = 0.13;

/// Share of the AmigoBot's weight on its driven wheels (estimate); the rest is on the
/// caster.
pub const AMIGOBOT_DRIVEN_LOAD_FRACTION: f64 = 0.85;

/// How far the AmigoBot's axle is ahead of its centre of mass, m: for the caster to carry
/// `1 - AMIGOBOT_DRIVEN_LOAD_FRACTION` of the weight, moments about the centre of mass
/// balance when it is that share of the axle-caster distance behind the axle.
pub const AMIGOBOT_AXLE_AHEAD_OF_COM_M: f64 =
    (1.0 - AMIGOBOT_DRIVEN_LOAD_FRACTION) * AMIGOBOT_CASTER_BEHIND_AXLE_M;

/// The ActivMedia AmigoBot of section IV.A: a differential drive with a rear caster.
///
/// The body frame's origin is the centre of mass. A caster that carries load needs the
/// centre of mass between it and the axle, so the axle is [`AMIGOBOT_AXLE_AHEAD_OF_COM_M`]
/// (19.5 mm) ahead of it: then 85 % of the weight is on the wheels and 15 % on the caster
/// 0.13 m behind the axle, and the moments about the centre of mass balance.
///
/// | parameter | value | source |
/// |---|---|---|
/// | footprint | 0.33 m x 0.28 m box, centred on the centre of mass | AmigoBot spec sheet: 33 cm long, 28 cm wide |
/// | mass | 3.6 kg | spec sheet |
/// | yaw inertia | 0.0562 kg m² | uniform box, m (l² + w²) / 12 |
/// | wheels | 2, radius 0.05 m, track 0.24 m, axle 19.5 mm ahead of the centre of mass | spec sheet: 10 cm wheels; track fits the 28 cm body; axle from the statics above |
/// | load on the driven wheels | 85 % (15 % on the rear caster, 0.13 m behind the axle) | estimate |
/// | top speed | 1.0 m/s (20 rad/s at the wheel) | spec sheet: about 1 m/s |
/// | motor | stall 0.4 N m, no-load 25 rad/s, spin inertia 1e-3 kg m², loss 2e-3 N m s | estimate: 4 m/s² at launch, 1.25 m/s free running |
/// | wheel loop | PI, kp 0.1 N m s/rad, ki 1.0 N m/rad, 120 Hz | chosen: 55 ms time constant gripping, loop gain 0.83 when slipping |
pub fn amigobot() -> ChassisModel {
    let motor = Motor {
        spin_inertia_kg_m2: 1e-3,
        stall_torque_n_m: 0.4,
        no_load_speed_rad_s: 25.0,
        viscous_loss_n_m_s: 2e-3,
    };
    let wheel = |y: f64| Wheel {
        position_m: Vector2::new(AMIGOBOT_AXLE_AHEAD_OF_COM_M, y),
        rolling_direction: Vector2::x(),
        radius_m: 0.05,
        kind: WheelKind::Standard,
        motor,
    };
    let (length_m, width_m, mass_kg) = (0.33, 0.28, 3.6);
    ChassisModel {
        name: "amigobot".into(),
        drive: DriveKind::Differential,
        footprint: Footprint::Box { length_m, width_m },
        body: BodyInertia {
            mass_kg,
            yaw_inertia_kg_m2: mass_kg * (length_m * length_m + width_m * width_m) / 12.0,
        },
        wheels: vec![wheel(0.12), wheel(-0.12)],
        driven_load_fraction: AMIGOBOT_DRIVEN_LOAD_FRACTION,
        wheel_speed_gains: WheelSpeedGains {
            kp_n_m_s_per_rad: 0.1,
            ki_n_m_per_rad: 1.0,
        },
        wheel_loop_rate_hz: 120.0,
        max_wheel_speed_rad_s: 20.0,
        body_friction: 0.3,
    }
}

/// The omniwheel robot of section IV.B: a three-wheel "kiwi" drive, small enough that two
/// of them fit 14.5 in (0.368 m) apart centre to centre with 6.8 cm between them.
///
/// | parameter | value | source |
/// |---|---|---|
/// | footprint | disc, radius 0.15 m | chosen to fit the paper's 14.5 in pair |
/// | mass | 3.0 kg | estimate for a student-built kiwi chassis |
/// | yaw inertia | 0.03375 kg m² | uniform disc, m r² / 2 |
/// | wheels | 3 omniwheels, radius 0.03 m, at 0.12 m from the centre, 90/210/330 deg, rolling tangentially | kiwi layout |
/// | roller friction | 0.03 | estimate for free-spinning rollers |
/// | top speed | 0.6 m/s (20 rad/s at the wheel) | well above the paper's 1 in/s |
/// | motor | stall 0.2 N m, no-load 24 rad/s, spin inertia 3e-4 kg m², loss 5e-4 N m s | estimate |
/// | wheel loop | PI, kp 0.03 N m s/rad, ki 0.3 N m/rad, 120 Hz | chosen like the AmigoBot's |
pub fn omnibot() -> ChassisModel {
    let motor = Motor {
        spin_inertia_kg_m2: 3e-4,
        stall_torque_n_m: 0.2,
        no_load_speed_rad_s: 24.0,
        viscous_loss_n_m_s: 5e-4,
    };
    let mount_radius_m = 0.12;
    let wheels = [90.0f64, 210.0, 330.0]
        .into_iter()
        .map(|deg| {
            let a = deg.to_radians();
            Wheel {
                position_m: Vector2::new(a.cos(), a.sin()) * mount_radius_m,
                rolling_direction: Vector2::new(-a.sin(), a.cos()),
                radius_m: 0.03,
                kind: WheelKind::Omni {
                    roller_friction: 0.03,
                },
                motor,
            }
        })
        .collect();
    let (radius_m, mass_kg) = (0.15, 3.0);
    ChassisModel {
        name: "omnibot".into(),
        drive: DriveKind::Omni,
        footprint: Footprint::Circle { radius_m },
        body: BodyInertia {
            mass_kg,
            yaw_inertia_kg_m2: 0.5 * mass_kg * radius_m * radius_m,
        },
        wheels,
        driven_load_fraction: 1.0,
        wheel_speed_gains: WheelSpeedGains {
            kp_n_m_s_per_rad: 0.03,
            ki_n_m_per_rad: 0.3,
        },
        wheel_loop_rate_hz: 120.0,
        max_wheel_speed_rad_s: 20.0,
        body_friction: 0.3,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn presets_are_valid_and_match_the_papers_robots() {
        for name in PRESET_NAMES {
            let model = preset(name).unwrap();
            model
                .validate()
                .unwrap_or_else(|e| panic!("preset {name}: {e}"));
            assert_eq!(model.name, name);
        }
        let amigo = amigobot();
        assert!((amigo.top_speed_m_s() - 1.0).abs() < 1e-12);
        let omni = omnibot();
        let Footprint::Circle { radius_m } = omni.footprint else {
            panic!("omnibot is round");
        };
        assert!(
            2.0 * radius_m < 14.5 * 0.0254,
            "two omnibots fit 14.5 in apart"
        );
        assert!(omni.top_speed_m_s() > 10.0 * 0.0254, "well above 1 in/s");
        assert!(preset("tank").is_none());
    }

    #[test]
    fn the_amigobots_loads_balance_about_its_centre_of_mass() {
        let amigo = amigobot();
        let axle_x = amigo.wheels[0].position_m.x;
        assert!(amigo.wheels.iter().all(|w| w.position_m.x == axle_x));
        let caster_x = axle_x - AMIGOBOT_CASTER_BEHIND_AXLE_M;
        let on_wheels = amigo.driven_load_fraction;
        let on_caster = 1.0 - on_wheels;
        assert!(on_caster > 0.0, "the caster carries load");
        let moment = on_wheels * axle_x + on_caster * caster_x;
        assert!(
            moment.abs() < 1e-15,
            "unbalanced moment {moment} (x weight)"
        );
        assert!(
            axle_x > 0.0 && caster_x < 0.0,
            "the centre of mass lies between them"
        );
    }
}
