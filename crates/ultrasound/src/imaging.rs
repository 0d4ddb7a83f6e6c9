//! The probe's imaging settings ([`Imaging`]: aperture, depth, frequency, gain, time-gain
//! compensation, dynamic range, image size) and the beam they image with: the pulse's axial
//! extent, the lateral and elevation widths, and the display's white level.

use crate::UltrasoundError;

/// The pulse's axial half-width (Gaussian σ), mm (chosen: a two-cycle pulse at 6 MHz is
/// 0.5 mm long).
pub(crate) const PULSE_SIGMA_MM: f64 = 0.2;

/// The elevation beam's Gaussian σ, mm: a linear array's slice thickness at its elevation
/// focus is about 1 mm (FWHM 1.4 mm with σ = 0.6 mm; Goldstein & Madrazo, "Slice-thickness
/// artifacts in gray-scale ultrasound", J. Clin. Ultrasound 9, 1981).
pub const ELEVATION_SIGMA_MM: f64 = 0.6;

/// The lateral point spread's Gaussian σ, mm (chosen: a linear array's lateral resolution
/// at 7.5 MHz is about 0.6 mm FWHM at the focus, Szabo 2014 ch. 7, against 0.5 mm axially).
pub(crate) const LATERAL_SIGMA_MM: f64 = 0.15;

/// The displayed level that saturates white, dB over the muscle's diffuse echo (chosen so that
/// muscle speckle shows mid-grey at 0 dB gain).
pub(crate) const WHITE_DB: f64 = 34.0;

/// The probe's imaging settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Imaging {
    /// Aperture (the image's width), mm.
    pub width_mm: f64,
    /// Imaging depth, mm.
    pub depth_mm: f64,
    /// Centre frequency, MHz (chosen: 7.5 MHz, a linear vascular probe's middle).
    pub frequency_mhz: f64,
    /// Overall gain, dB.
    pub gain_db: f64,
    /// The attenuation the time-gain compensation undoes, dB/cm/MHz (one way; 0.7 chosen, the
    /// middle of soft tissue's 0.54–0.75 in Culjat et al. 2010).
    pub tgc_db_cm_mhz: f64,
    /// Displayed dynamic range, dB.
    pub dynamic_range_db: f64,
    /// Image width, pixels.
    pub width_px: u32,
    /// Image height, pixels.
    pub height_px: u32,
}

impl Default for Imaging {
    fn default() -> Self {
        Self {
            width_mm: 40.0,
            depth_mm: 50.0,
            frequency_mhz: 7.5,
            gain_db: 0.0,
            tgc_db_cm_mhz: 0.7,
            dynamic_range_db: 60.0,
            width_px: 256,
            height_px: 256,
        }
    }
}

impl Imaging {
    /// Checks the ranges: aperture 10–80 mm, depth 10–150 mm, 16–4096 pixels a side, gain
    /// within ±60 dB, frequency 1–20 MHz.
    pub fn validate(&self) -> Result<(), UltrasoundError> {
        let bad = |m: String| Err(UltrasoundError::Parameter(m));
        if !(self.width_mm.is_finite() && (10.0..=80.0).contains(&self.width_mm)) {
            return bad(format!("width {} mm: must be 10 to 80 mm", self.width_mm));
        }
        if !(self.depth_mm.is_finite() && (10.0..=150.0).contains(&self.depth_mm)) {
            return bad(format!("depth {} mm: must be 10 to 150 mm", self.depth_mm));
        }
        if !(self.gain_db.is_finite() && (-60.0..=60.0).contains(&self.gain_db)) {
            return bad(format!(
                "gain {} dB: must be within -60 to 60 dB",
                self.gain_db
            ));
        }
        if !(self.frequency_mhz.is_finite() && (1.0..=20.0).contains(&self.frequency_mhz)) {
            return bad(format!(
                "frequency {} MHz: must be 1 to 20 MHz",
                self.frequency_mhz
            ));
        }
        for (name, v) in [("width", self.width_px), ("height", self.height_px)] {
            if !(16..=4096).contains(&v) {
                return bad(format!("image {name} {v} px: must be 16 to 4096 pixels"));
            }
        }
        if !(self.dynamic_range_db.is_finite() && self.dynamic_range_db > 1.0) {
            return bad(format!(
                "dynamic range {} dB: must be above 1 dB",
                self.dynamic_range_db
            ));
        }
        Ok(())
    }

    /// Millimetres per (square) pixel: the field (aperture × depth) fits the image.
    pub fn mm_per_px(&self) -> f64 {
        (self.width_mm / f64::from(self.width_px)).max(self.depth_mm / f64::from(self.height_px))
    }

    /// The lateral position of the centre of image column `i` (a scan line), mm from the
    /// probe's axis (negative on the image's left).
    pub(crate) fn line_x_mm(&self, i: usize) -> f64 {
        (i as f64 + 0.5 - f64::from(self.width_px) / 2.0) * self.mm_per_px()
    }

    /// Whether image column `i` lies under the aperture (a column beside it stays black).
    pub(crate) fn in_aperture(&self, i: usize) -> bool {
        self.line_x_mm(i).abs() <= 0.5 * self.width_mm
    }
}
