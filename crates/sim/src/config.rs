//! The simulator's configuration ([`SimConfig`]), deserialisable from TOML, with defaults for
//! every field so that an empty file is a valid, perfect bench with three 34401A meters and an
//! ND 28x readout.
//!
//! ```toml
//! time_scale = 0.001          # wall seconds per simulated second
//! seed = 7
//! [block]
//! noise_v = 2e-6
//! [bench]
//! angle_setting_sigma_arcsec = 3.3
//! [bench.magnitudes]          # or [bench.errors] with explicit alpha1..alpha3
//! alpha1_arcsec = 5.0
//! alpha2_arcsec = 5.0
//! alpha3_arcsec = 90.0
//! [instruments]
//! voltmeters = "three_34401a"   # or "scanner_34970a", "none"
//! readout = "nd28x"             # or "nd1100", "none"
//! [instruments.stage]           # present: an SMC100 drives the shaft; absent: manual head
//! speed_deg_per_s = 20.0
//! [instruments.chamber]         # present: a Watlow F4 chamber holds the block (role chamber)
//! tau_air_s = 600.0
//! tau_block_s = 1800.0
//! ```

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use trical_solver::simulate::typical_block;
use trical_solver::{BenchErrors, Mounting};

use crate::error::SimError;

/// Everything the simulated bench needs to start.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SimConfig {
    /// Wall seconds per simulated second (1 = real time, 0.001 = a thousand times faster).
    pub time_scale: f64,
    /// Seed of every random draw (bench errors from magnitudes, noise, angle-setting errors).
    pub seed: u64,
    /// Local gravity, m/s^2; reported only (the block's voltages are in units of g).
    pub local_g_mps2: f64,
    /// The true block.
    pub block: BlockConfig,
    /// The stand's errors and encoder.
    pub bench: BenchConfig,
    /// Which emulators to start.
    pub instruments: InstrumentsConfig,
    /// The simulated operator of the manual dividing head.
    pub operator: OperatorConfig,
    /// Each channel's settling after a move (`[transient]`; absent: outputs settle at once).
    pub transient: Option<crate::transient::TransientConfig>,
    /// Where to write the ports file (TOML `[ports]` table); rewritten when a port comes back.
    pub ports_file: Option<PathBuf>,
    /// A directory in which to keep one stable symbolic link per role (`<dir>/dmm_x`, ...) to the
    /// current pseudo-terminal; a vanished port's link is removed, and made again on return.
    pub links_dir: Option<PathBuf>,
}

impl Default for SimConfig {
    fn default() -> Self {
        SimConfig {
            time_scale: 1.0,
            seed: 1,
            local_g_mps2: trical_solver::units::STANDARD_GRAVITY_MPS2,
            block: BlockConfig::default(),
            bench: BenchConfig::default(),
            instruments: InstrumentsConfig::default(),
            operator: OperatorConfig::default(),
            transient: None,
            ports_file: None,
            links_dir: None,
        }
    }
}

/// The true block: coefficients at a reference temperature and how they change.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BlockConfig {
    /// Zero offsets `U0x, U0y, U0z` at the reference temperature, volts.
    pub u0_v: [f64; 3],
    /// `K` at the reference temperature, row `i` = channel `i`, V/g.
    pub k_v_per_g: [[f64; 3]; 3],
    /// One-sigma white noise of every reading of every channel, volts.
    pub noise_v: f64,
    /// Second-order terms, the squares: `U_i += sum_j second_order[i][j] * a_j^2`, V/g^2 (the
    /// channel's own square is IEEE 1293's K2 times K_ii).
    pub second_order_v_per_g2: [[f64; 3]; 3],
    /// Second-order terms, the cross-coupling products: `U_i += p[i][0] a_x a_y + p[i][1] a_x
    /// a_z + p[i][2] a_y a_z`, V/g^2. With the squares, all six terms of each channel.
    pub second_order_products_v_per_g2: [[f64; 3]; 3],
    /// Drift of each zero offset, volts per simulated hour since the bench started.
    pub bias_drift_v_per_h: [f64; 3],
    /// First-order temperature coefficient of each of the 12 coefficients, per degree C, in the
    /// solver's order (`U0x, U0y, U0z`, then `K` row by row): V/C for offsets, V/g/C for `K`.
    pub temperature_coefficients_per_c: [f64; 12],
    /// Second-order temperature coefficient of each of the 12 coefficients, per degree C
    /// squared, same order: V/C^2 for offsets, V/g/C^2 for `K`. A coefficient at temperature
    /// `T` is `c_ref + tc1 (T - T_ref) + tc2 (T - T_ref)^2`.
    pub temperature_coefficients_per_c2: [f64; 12],
    /// Temperature at which `u0_v` and `k_v_per_g` hold, C.
    pub reference_temperature_c: f64,
    /// The block's temperature at the start, C.
    pub temperature_c: f64,
}

impl Default for BlockConfig {
    fn default() -> Self {
        let typical = typical_block();
        BlockConfig {
            u0_v: typical.u0_array(),
            k_v_per_g: typical.k_rows(),
            noise_v: 2e-6,
            second_order_v_per_g2: [[0.0; 3]; 3],
            second_order_products_v_per_g2: [[0.0; 3]; 3],
            bias_drift_v_per_h: [0.0; 3],
            temperature_coefficients_per_c: [0.0; 12],
            temperature_coefficients_per_c2: [0.0; 12],
            reference_temperature_c: 20.0,
            temperature_c: 20.0,
        }
    }
}

impl BlockConfig {
    /// The same block with the example temperature dependence of [`BlockConfig::thermal_example`].
    pub fn with_thermal_example(mut self) -> Self {
        let example = BlockConfig::thermal_example();
        self.temperature_coefficients_per_c = example.temperature_coefficients_per_c;
        self.temperature_coefficients_per_c2 = example.temperature_coefficients_per_c2;
        self
    }

    /// The default block with a temperature dependence typical of servo (quartz flexure)
    /// accelerometers, different per channel so that a mix-up shows: offsets 25..40 uV/C
    /// (25..40 ug/C at 1 V/g) and 0.3..0.5 uV/C^2, scale factors 80..120 ppm/C and 0.3..0.5
    /// ppm/C^2, cross terms (misalignment) 2..5 urad/C.
    pub fn thermal_example() -> Self {
        BlockConfig {
            temperature_coefficients_per_c: [
                30e-6, -25e-6, 40e-6, // U0x U0y U0z, V/C
                1.0e-4, 2e-6, -3e-6, // Kxx Kxy Kxz, V/g/C
                -4e-6, -0.8e-4, 5e-6, // Kyx Kyy Kyz
                2.5e-6, -2e-6, 1.2e-4, // Kzx Kzy Kzz
            ],
            temperature_coefficients_per_c2: [
                5e-7, -3e-7, 4e-7, // V/C^2
                4e-7, 0.0, 1e-8, // V/g/C^2
                0.0, -5e-7, 0.0, //
                -1e-8, 0.0, 3e-7, //
            ],
            ..BlockConfig::default()
        }
    }
}

/// Bounds of the stand's systematic errors, from which one stand is drawn with the seed
/// (uniform in `+-bound`, as `trical_solver::simulate::BenchErrorMagnitudes`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MagnitudesConfig {
    /// alpha1 bound (shaft tilt), arc-seconds.
    pub alpha1_arcsec: f64,
    /// alpha2 bound (zero of the shaft angle), arc-seconds.
    pub alpha2_arcsec: f64,
    /// alpha3 bound per rotation axis per mounting (bracket), arc-seconds.
    pub alpha3_arcsec: f64,
}

impl Default for MagnitudesConfig {
    fn default() -> Self {
        // The seed's bench, method.md section 4.
        MagnitudesConfig {
            alpha1_arcsec: 5.0,
            alpha2_arcsec: 5.0,
            alpha3_arcsec: 90.0,
        }
    }
}

/// The stand: systematic errors, angle setting and the encoder.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BenchConfig {
    /// Explicit alpha1, alpha2, alpha3 (takes precedence over `magnitudes`).
    pub errors: Option<BenchErrors>,
    /// Bounds to draw alpha1..alpha3 from with the seed; neither this nor `errors`: a perfect stand.
    pub magnitudes: Option<MagnitudesConfig>,
    /// alpha4, one sigma: where the operator leaves the manual head relative to the target, or
    /// the stage's positioning error, arc-seconds.
    pub angle_setting_sigma_arcsec: f64,
    /// Resolution of the angle encoder, arc-seconds (0.36" = 0.0001 deg).
    pub encoder_resolution_arcsec: f64,
    /// Mounting of the block at the start.
    pub initial_mounting: Mounting,
    /// Shaft angle at the start, degrees.
    pub initial_shaft_deg: f64,
}

impl Default for BenchConfig {
    fn default() -> Self {
        BenchConfig {
            errors: None,
            magnitudes: None,
            angle_setting_sigma_arcsec: 0.0,
            encoder_resolution_arcsec: 0.36,
            initial_mounting: Mounting::M1,
            initial_shaft_deg: 0.0,
        }
    }
}

/// Which voltmeters read the block.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Voltmeters {
    /// Three 34401A meters, one per channel (roles `dmm_x`, `dmm_y`, `dmm_z`).
    #[serde(rename = "three_34401a")]
    Three34401a,
    /// One 34970A scanner with three channels (role `scanner`).
    #[serde(rename = "scanner_34970a")]
    Scanner34970a,
    /// Three Keysight 34465A on the LAN (roles `dmm_x`, `dmm_y`, `dmm_z`: each a raw socket
    /// and VXI-11 at `lan_hosts`).
    #[serde(rename = "three_34465a")]
    Three34465a,
    /// Three HP 3458A on GPIB at `gpib_addresses`, behind one Prologix adapter on a pty
    /// (role `gpib_adapter`).
    #[serde(rename = "three_3458a")]
    Three3458a,
    /// No voltmeter.
    #[serde(rename = "none")]
    None,
}

/// Which encoder readout reports the shaft angle.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ReadoutKind {
    /// Heidenhain ND 28x: decimal degrees.
    Nd28x,
    /// Heidenhain ND 1100: degrees, minutes, seconds.
    Nd1100,
    /// No readout.
    None,
}

/// The emulators to start.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct InstrumentsConfig {
    /// Three 34401A or one 34970A (or none).
    pub voltmeters: Voltmeters,
    /// The scanner's channels reading `Ux`, `Uy`, `Uz` (in that order).
    pub scanner_channels: [u16; 3],
    /// With `three_34465a`: each meter's address (x, y, z). Default 127.0.0.1 for all three.
    pub lan_hosts: [String; 3],
    /// With `three_34465a`: the raw socket's port (5025 on a real meter); 0 (the default):
    /// a free port each (the meters may then share one address).
    pub lan_socket_port: u16,
    /// With `three_34465a`: serve a VXI-11 portmapper on port 111 of each meter's address
    /// (needs distinct `lan_hosts`, e.g. 127.0.0.11..13, and the right to bind port 111).
    /// Default false.
    pub vxi11_portmapper: bool,
    /// With `three_34465a`: which resource the bench reports for each meter: `"socket"`
    /// (`TCPIP::HOST::PORT::SOCKET`, the default) or `"vxi11"` (`TCPIP::HOST::inst0::INSTR`,
    /// needs `vxi11_portmapper`).
    pub lan_resource: String,
    /// With `three_3458a`: the meters' GPIB addresses (x, y, z). Default 22, 23, 24.
    pub gpib_addresses: [u8; 3],
    /// The encoder's readout.
    pub readout: ReadoutKind,
    /// Decimal places of the ND 28x display (1..=6; 4 = 0.0001 deg).
    pub readout_decimals: u8,
    /// What the ND 28x sends in its sorting-status position: `" "` (sorting off, the
    /// default), `"<"`, `"="`, `">"` or `"?"`.
    pub readout_sorting: String,
    /// What the ND 28x sends in its measurement-series position: `" "` (no series, the
    /// default), `"S"`, `"A"`, `"G"` or `"D"`.
    pub readout_series: String,
    /// The ND 1100's axis label (up to 2 characters, e.g. `"A"`); empty: labels suppressed.
    /// Default `"A"`.
    pub readout_label: String,
    /// The ND 1100's line terminator: `"cr"` (the factory default) or `"crlf"`.
    pub readout_line_end: String,
    /// An SMC100 stage driving the shaft; absent: a manual dividing head.
    pub stage: Option<StageConfig>,
    /// A thermal chamber around the block, with a Watlow F4 controller on Modbus RTU (role
    /// `chamber`); absent: the block's temperature changes only when set.
    pub chamber: Option<ChamberConfig>,
}

impl Default for InstrumentsConfig {
    fn default() -> Self {
        InstrumentsConfig {
            voltmeters: Voltmeters::Three34401a,
            scanner_channels: [101, 102, 103],
            lan_hosts: std::array::from_fn(|_| "127.0.0.1".to_string()),
            lan_socket_port: 0,
            vxi11_portmapper: false,
            lan_resource: "socket".to_string(),
            gpib_addresses: [22, 23, 24],
            readout: ReadoutKind::Nd28x,
            readout_decimals: 4,
            readout_sorting: " ".to_string(),
            readout_series: " ".to_string(),
            readout_label: "A".to_string(),
            readout_line_end: "cr".to_string(),
            stage: None,
            chamber: None,
        }
    }
}

/// The SMC100 motorised rotation stage.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct StageConfig {
    /// Controller address (the number in front of every command), 1..=31.
    pub address: u8,
    /// Speed of a move, degrees per simulated second.
    pub speed_deg_per_s: f64,
    /// Fixed part of the home search, simulated seconds (plus the travel back to 0).
    pub home_search_s: f64,
    /// Lowest allowed target, degrees.
    pub min_deg: f64,
    /// Highest allowed target, degrees.
    pub max_deg: f64,
}

impl Default for StageConfig {
    fn default() -> Self {
        StageConfig {
            address: 1,
            speed_deg_per_s: 20.0,
            home_search_s: 2.0,
            min_deg: -720.0,
            max_deg: 720.0,
        }
    }
}

/// The thermal chamber: its controller's Modbus registers and the thermal time constants (see
/// [`crate::thermal`]). Air and block start at the block's `temperature_c`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ChamberConfig {
    /// Modbus slave address, 1..=247.
    pub address: u8,
    /// Register of the process value (the chamber air), read with function 03.
    pub pv_register: u16,
    /// Register of the set point, read with 03 and written with 06.
    pub set_point_register: u16,
    /// Whether the block's temperature is readable, as a second input's process value (an F4
    /// with a sensor on the block), at `block_register`.
    pub expose_block_temperature: bool,
    /// Register of the block's temperature (104: input 2 on an F4).
    pub block_register: u16,
    /// Degrees Celsius per count of every temperature register (0.1: one decimal place).
    pub scale_c_per_count: f64,
    /// Lowest set point accepted (a lower one gets exception 03, illegal data value), C.
    pub set_point_min_c: f64,
    /// Highest set point accepted, C.
    pub set_point_max_c: f64,
    /// Time constant of the air's approach to the set point, simulated seconds.
    pub tau_air_s: f64,
    /// Time constant of the block's approach to the air, simulated seconds.
    pub tau_block_s: f64,
    /// Fastest change of the air either way, C per simulated minute; 0 = no limit.
    pub max_ramp_c_per_min: f64,
    /// Fastest heating of the air (the heater's power), C per simulated minute; 0 = only
    /// `max_ramp_c_per_min`. The tighter of the two applies.
    pub max_heating_c_per_min: f64,
    /// Fastest cooling of the air (the compressor's power), C per simulated minute; 0 = only
    /// `max_ramp_c_per_min`. The tighter of the two applies.
    pub max_cooling_c_per_min: f64,
    /// The controller's overshoot of a set-point step, as a fraction of the step (0.1: a
    /// 20 C step peaks 2 C beyond the set point), 0 <= overshoot < 1; 0: the plain
    /// first-order approach. See [`crate::thermal`].
    pub overshoot: f64,
    /// The set point at the start; absent: the block's starting temperature (no change).
    pub initial_set_point_c: Option<f64>,
}

impl Default for ChamberConfig {
    fn default() -> Self {
        ChamberConfig {
            address: 1,
            pv_register: 100,
            set_point_register: 300,
            expose_block_temperature: true,
            block_register: 104,
            scale_c_per_count: 0.1,
            set_point_min_c: -70.0,
            set_point_max_c: 180.0,
            tau_air_s: 600.0,
            tau_block_s: 1800.0,
            max_ramp_c_per_min: 0.0,
            max_heating_c_per_min: 0.0,
            max_cooling_c_per_min: 0.0,
            overshoot: 0.0,
            initial_set_point_c: None,
        }
    }
}

impl ChamberConfig {
    fn validate(&self) -> Result<(), SimError> {
        let bad = |what: String| Err(SimError::Config(format!("instruments.chamber.{what}")));
        if !(1..=247).contains(&self.address) {
            return bad(format!("address must be in 1..=247, got {}", self.address));
        }
        let registers = [self.pv_register, self.set_point_register];
        if registers[0] == registers[1]
            || (self.expose_block_temperature && registers.contains(&self.block_register))
        {
            return bad("pv_register, set_point_register and block_register must differ".into());
        }
        if !(self.scale_c_per_count.is_finite() && self.scale_c_per_count > 0.0) {
            return bad("scale_c_per_count must be positive".into());
        }
        let (min, max) = (self.set_point_min_c, self.set_point_max_c);
        let limit = f64::from(i16::MAX) * self.scale_c_per_count;
        if !(min.is_finite() && max.is_finite() && min < max && -limit <= min && max <= limit) {
            return bad(format!(
                "needs finite set_point_min_c < set_point_max_c within +-{limit} C (16-bit counts)"
            ));
        }
        for (name, tau) in [
            ("tau_air_s", self.tau_air_s),
            ("tau_block_s", self.tau_block_s),
        ] {
            if !(tau.is_finite() && tau > 0.0) {
                return bad(format!("{name} must be positive, got {tau}"));
            }
        }
        for (name, rate) in [
            ("max_ramp_c_per_min", self.max_ramp_c_per_min),
            ("max_heating_c_per_min", self.max_heating_c_per_min),
            ("max_cooling_c_per_min", self.max_cooling_c_per_min),
        ] {
            if !(rate.is_finite() && rate >= 0.0) {
                return bad(format!("{name} must be finite and >= 0, got {rate}"));
            }
        }
        if !(0.0..1.0).contains(&self.overshoot) {
            return bad(format!(
                "overshoot must be in 0..1 (a fraction of the step), got {}",
                self.overshoot
            ));
        }
        if let Some(sp) = self.initial_set_point_c {
            if !(min..=max).contains(&sp) {
                return bad(format!("initial_set_point_c {sp} is outside {min}..={max}"));
            }
        }
        Ok(())
    }
}

/// The simulated operator of the manual head.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OperatorConfig {
    /// Simulated seconds between [`crate::RunningBench::announce_target`] and the head being
    /// turned there.
    pub delay_s: f64,
}

impl Default for OperatorConfig {
    fn default() -> Self {
        OperatorConfig { delay_s: 5.0 }
    }
}

impl SimConfig {
    /// Parses a configuration from TOML text and validates it.
    pub fn from_toml_str(text: &str) -> Result<Self, SimError> {
        let config: SimConfig = toml::from_str(text)?;
        config.validate()?;
        Ok(config)
    }

    /// Reads, parses and validates a configuration file.
    pub fn from_file(path: &Path) -> Result<Self, SimError> {
        let text = std::fs::read_to_string(path).map_err(|source| SimError::ConfigFile {
            path: path.to_path_buf(),
            source,
        })?;
        Self::from_toml_str(&text)
    }

    /// The same configuration with the example temperature dependence of the block
    /// ([`BlockConfig::thermal_example`]) and a chamber (the default [`ChamberConfig`] unless one
    /// is configured already).
    pub fn with_thermal_example(mut self) -> Self {
        self.block = self.block.with_thermal_example();
        if self.instruments.chamber.is_none() {
            self.instruments.chamber = Some(ChamberConfig::default());
        }
        self
    }

    /// A fast, noise-free, perfect bench for tests: `time_scale` as given, no operator delay.
    pub fn for_tests(time_scale: f64) -> Self {
        SimConfig {
            time_scale,
            operator: OperatorConfig { delay_s: 0.0 },
            ..SimConfig::default()
        }
    }

    /// Checks every value's range; [`crate::SimBench::start`] calls it.
    pub fn validate(&self) -> Result<(), SimError> {
        let bad = |what: String| Err(SimError::Config(what));
        if !(self.time_scale.is_finite() && self.time_scale > 0.0 && self.time_scale <= 1000.0) {
            return bad(format!(
                "time_scale must be in (0, 1000], got {}",
                self.time_scale
            ));
        }
        if !(self.local_g_mps2.is_finite() && self.local_g_mps2 > 0.0) {
            return bad(format!(
                "local_g_mps2 must be positive, got {}",
                self.local_g_mps2
            ));
        }
        let b = &self.block;
        let scalars = [b.reference_temperature_c, b.temperature_c, b.noise_v];
        let mut all_block = b
            .u0_v
            .iter()
            .chain(b.k_v_per_g.iter().flatten())
            .chain(b.second_order_v_per_g2.iter().flatten())
            .chain(b.second_order_products_v_per_g2.iter().flatten())
            .chain(b.bias_drift_v_per_h.iter())
            .chain(b.temperature_coefficients_per_c.iter())
            .chain(b.temperature_coefficients_per_c2.iter())
            .chain(scalars.iter());
        if all_block.any(|v| !v.is_finite()) {
            return bad("every [block] value must be finite".into());
        }
        if b.noise_v < 0.0 {
            return bad(format!("block.noise_v must be >= 0, got {}", b.noise_v));
        }
        let s = &self.bench;
        non_negative(
            "bench.angle_setting_sigma_arcsec",
            s.angle_setting_sigma_arcsec,
        )?;
        non_negative(
            "bench.encoder_resolution_arcsec",
            s.encoder_resolution_arcsec,
        )?;
        if !s.initial_shaft_deg.is_finite() {
            return bad("bench.initial_shaft_deg must be finite".into());
        }
        if let Some(m) = &s.magnitudes {
            non_negative("bench.magnitudes.alpha1_arcsec", m.alpha1_arcsec)?;
            non_negative("bench.magnitudes.alpha2_arcsec", m.alpha2_arcsec)?;
            non_negative("bench.magnitudes.alpha3_arcsec", m.alpha3_arcsec)?;
        }
        if let Some(e) = &s.errors {
            let finite = [e.shaft_tilt_arcsec, e.phi_zero_arcsec]
                .iter()
                .chain(e.bracket_arcsec.values().flatten())
                .all(|v| v.is_finite());
            if !finite {
                return bad("every bench.errors value must be finite".into());
            }
        }
        let i = &self.instruments;
        let ch = i.scanner_channels;
        if ch.iter().any(|c| !(101..=399).contains(c))
            || ch[0] == ch[1]
            || ch[1] == ch[2]
            || ch[0] == ch[2]
        {
            return bad(format!(
                "instruments.scanner_channels must be three distinct channels in 101..=399, got {ch:?}"
            ));
        }
        let g = i.gpib_addresses;
        if g.iter().any(|a| *a > 30) || g[0] == g[1] || g[1] == g[2] || g[0] == g[2] {
            return bad(format!(
                "instruments.gpib_addresses must be three distinct addresses in 0..=30, got {g:?}"
            ));
        }
        if !matches!(i.lan_resource.as_str(), "socket" | "vxi11") {
            return bad(format!(
                "instruments.lan_resource must be \"socket\" or \"vxi11\", got {:?}",
                i.lan_resource
            ));
        }
        if i.lan_resource == "vxi11" && !i.vxi11_portmapper {
            return bad(
                "instruments.lan_resource = \"vxi11\" needs vxi11_portmapper = true".into(),
            );
        }
        let distinct_hosts = i.lan_hosts[0] != i.lan_hosts[1]
            && i.lan_hosts[1] != i.lan_hosts[2]
            && i.lan_hosts[0] != i.lan_hosts[2];
        if (i.vxi11_portmapper || i.lan_socket_port != 0) && !distinct_hosts {
            return bad(format!(
                "instruments.lan_hosts must be three distinct addresses with a fixed lan_socket_port or \
                 vxi11_portmapper (each meter listens on its own), got {:?}",
                i.lan_hosts
            ));
        }
        if !matches!(i.readout_sorting.as_str(), " " | "<" | "=" | ">" | "?") {
            return bad(format!(
                "instruments.readout_sorting must be one of \" \", \"<\", \"=\", \">\", \"?\", got {:?}",
                i.readout_sorting
            ));
        }
        if !matches!(i.readout_series.as_str(), " " | "S" | "A" | "G" | "D") {
            return bad(format!(
                "instruments.readout_series must be one of \" \", \"S\", \"A\", \"G\", \"D\", got {:?}",
                i.readout_series
            ));
        }
        if i.readout_label.chars().count() > 2
            || !i.readout_label.chars().all(|c| c.is_ascii_graphic())
        {
            return bad(format!(
                "instruments.readout_label must be up to 2 printable characters, got {:?}",
                i.readout_label
            ));
        }
        if !matches!(i.readout_line_end.as_str(), "cr" | "crlf") {
            return bad(format!(
                "instruments.readout_line_end must be \"cr\" or \"crlf\", got {:?}",
                i.readout_line_end
            ));
        }
        if !(1..=6).contains(&i.readout_decimals) {
            return bad(format!(
                "instruments.readout_decimals must be in 1..=6, got {}",
                i.readout_decimals
            ));
        }
        if let Some(stage) = &i.stage {
            if !(1..=31).contains(&stage.address) {
                return bad(format!(
                    "instruments.stage.address must be in 1..=31, got {}",
                    stage.address
                ));
            }
            if !(stage.speed_deg_per_s.is_finite() && stage.speed_deg_per_s > 0.0) {
                return bad("instruments.stage.speed_deg_per_s must be positive".into());
            }
            non_negative("instruments.stage.home_search_s", stage.home_search_s)?;
            if !(stage.min_deg.is_finite()
                && stage.max_deg.is_finite()
                && stage.min_deg < stage.max_deg)
            {
                return bad("instruments.stage needs finite min_deg < max_deg".into());
            }
        }
        if let Some(chamber) = &i.chamber {
            chamber.validate()?;
        }
        non_negative("operator.delay_s", self.operator.delay_s)?;
        if let Some(transient) = &self.transient {
            transient.validate().map_err(SimError::Config)?;
        }
        Ok(())
    }
}

fn non_negative(name: &str, value: f64) -> Result<(), SimError> {
    if value.is_finite() && value >= 0.0 {
        Ok(())
    } else {
        Err(SimError::Config(format!(
            "{name} must be finite and >= 0, got {value}"
        )))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn empty_file_is_the_default() {
        let config = SimConfig::from_toml_str("").unwrap();
        assert_eq!(config, SimConfig::default());
        assert_eq!(config.instruments.voltmeters, Voltmeters::Three34401a);
    }

    #[test]
    fn full_file_parses() {
        let text = r#"
            time_scale = 0.01
            seed = 9
            ports_file = "/tmp/ports.toml"
            [block]
            noise_v = 1e-5
            bias_drift_v_per_h = [1e-6, 0.0, 0.0]
            [bench]
            angle_setting_sigma_arcsec = 3.3
            initial_mounting = "M2"
            [bench.errors]
            shaft_tilt_arcsec = 4.0
            phi_zero_arcsec = -2.0
            [bench.errors.bracket_arcsec]
            M1 = [10.0, -20.0, 30.0]
            M2 = [0.0, 5.0, 0.0]
            [instruments]
            voltmeters = "scanner_34970a"
            scanner_channels = [201, 202, 203]
            readout = "nd1100"
            [instruments.stage]
            speed_deg_per_s = 10.0
            [operator]
            delay_s = 1.5
        "#;
        let config = SimConfig::from_toml_str(text).unwrap();
        let errors = config.bench.errors.as_ref().unwrap();
        assert_eq!(errors.bracket_arcsec[&Mounting::M1], [10.0, -20.0, 30.0]);
        assert_eq!(config.bench.initial_mounting, Mounting::M2);
        assert_eq!(config.instruments.voltmeters, Voltmeters::Scanner34970a);
        assert_eq!(config.instruments.readout, ReadoutKind::Nd1100);
        assert_eq!(config.instruments.stage.unwrap().address, 1);
        assert_eq!(config.operator.delay_s, 1.5);
    }

    #[test]
    fn bad_values_are_refused() {
        assert!(SimConfig::from_toml_str("time_scale = 0.0").is_err());
        assert!(SimConfig::from_toml_str("bogus = 1").is_err());
        assert!(SimConfig::from_toml_str("[block]\nnoise_v = -1.0").is_err());
        assert!(
            SimConfig::from_toml_str("[instruments]\nscanner_channels = [101, 101, 102]").is_err()
        );
        assert!(SimConfig::from_toml_str("[instruments.stage]\naddress = 40").is_err());
        for chamber in [
            "tau_air_s = 0.0",
            "address = 0",
            "block_register = 100",
            "set_point_min_c = 200.0",
            "initial_set_point_c = 500.0",
            "scale_c_per_count = 0.001",
            "bogus = 1",
        ] {
            let text = format!("[instruments.chamber]\n{chamber}");
            assert!(SimConfig::from_toml_str(&text).is_err(), "{chamber}");
        }
    }

    #[test]
    fn chamber_and_thermal_example_parse() {
        let config = SimConfig::from_toml_str(
            "[block]\ntemperature_coefficients_per_c2 = [1e-7, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, \
             0.0, 0.0, 0.0, 0.0, 0.0]\n[instruments.chamber]\ntau_air_s = 300.0\n\
             max_ramp_c_per_min = 2.0\nexpose_block_temperature = false\nblock_register = 100",
        )
        .unwrap();
        let chamber = config.instruments.chamber.unwrap();
        assert_eq!((chamber.tau_air_s, chamber.tau_block_s), (300.0, 1800.0));
        assert_eq!(chamber.max_ramp_c_per_min, 2.0);
        assert_eq!(config.block.temperature_coefficients_per_c2[0], 1e-7);
        let example = SimConfig::for_tests(0.001).with_thermal_example();
        example.validate().unwrap();
        assert_eq!(example.instruments.chamber, Some(ChamberConfig::default()));
        assert_eq!(example.block.temperature_coefficients_per_c[0], 30e-6);
        assert_eq!(example.block.u0_v, BlockConfig::default().u0_v);
    }

    #[test]
    fn the_example_file_parses() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/sim-bench.toml");
        let config = SimConfig::from_file(&path).unwrap();
        // The chamber's table holds the defaults, and the block the thermal example's
        // temperature coefficients.
        assert_eq!(config.instruments.chamber, Some(ChamberConfig::default()));
        let example = BlockConfig::thermal_example();
        assert_eq!(
            config.block.temperature_coefficients_per_c,
            example.temperature_coefficients_per_c
        );
        assert_eq!(
            config.block.temperature_coefficients_per_c2,
            example.temperature_coefficients_per_c2
        );
    }
}
