//! The acoustic properties of each tissue role: characteristic impedance, attenuation and
//! diffuse echogenicity.
//!
//! Impedance and attenuation are the tabulated values of Culjat, Goldenberg, Tewari & Singh,
//! "A review of tissue substitutes for ultrasound imaging", Ultrasound Med. Biol. 36(6),
//! 861–873, 2010 (table 1, which compiles Duck, "Physical Properties of Tissue", Academic
//! Press 1990, and Goss, Johnston & Dunn, J. Acoust. Soc. Am. 64, 1978): attenuation in
//! dB/(cm·MHz), taken as linear in frequency (a fair fit for soft tissue over 2–10 MHz,
//! Szabo, "Diagnostic Ultrasound Imaging", 2nd ed. 2014, ch. 4).
//!
//! Echogenicity (the diffuse backscatter amplitude, dB relative to muscle) is chosen to
//! match the textbook appearance: dermis hyperechoic, subcutaneous fat hypoechoic, muscle
//! intermediate, blood anechoic (its backscatter is some 30–40 dB below that of soft tissue
//! at clinical frequencies: Shung, Sigelmann & Reid, IEEE Trans. Biomed. Eng. 23, 1976).

use clem_scene::TissueRole;

/// What the beam meets at a point.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Medium {
    /// Coupling gel between the probe face and a skin that curves away from it: anechoic.
    Gel,
    /// A tissue of the scene (by role).
    Tissue(TissueRole),
    /// Inside the body but in no inner tissue, deeper than the skin: generic soft tissue
    /// (muscle-like, as the needle model treats it).
    SoftTissue,
}

/// Acoustic constants of one medium.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Acoustic {
    /// Characteristic acoustic impedance, MRayl.
    pub impedance_mrayl: f64,
    /// Attenuation, dB per cm per MHz (one way).
    pub attenuation_db_cm_mhz: f64,
    /// Diffuse backscatter amplitude relative to muscle, dB.
    pub echo_db: f64,
}

impl Medium {
    /// The medium's constants (see the module docs for the sources).
    pub fn acoustic(self) -> Acoustic {
        let a = |impedance_mrayl, attenuation_db_cm_mhz, echo_db| Acoustic {
            impedance_mrayl,
            attenuation_db_cm_mhz,
            echo_db,
        };
        match self {
            // Ultrasound gel is water-like (1.5 MRayl, ~0.002 dB/cm/MHz, Duck 1990 for water);
            // chosen 1.55 so that the gel/skin interface is weak, as it is on a scanner.
            Medium::Gel => a(1.55, 0.0, -80.0),
            // Skin: 1.99 MRayl, 0.35 dB/cm/MHz (Culjat et al. 2010); dermis hyperechoic.
            Medium::Tissue(TissueRole::Skin) => a(1.99, 0.35, 8.0),
            // Fat: 1.38 MRayl, 0.63 dB/cm/MHz (Culjat et al. 2010); hypoechoic.
            Medium::Tissue(TissueRole::Fat) => a(1.38, 0.63, -13.0),
            // Muscle: 1.70 MRayl, 1.09 dB/cm/MHz (Culjat et al. 2010); the reference.
            Medium::Tissue(TissueRole::Muscle) | Medium::SoftTissue => a(1.70, 1.09, 0.0),
            // Cortical bone: 7.8 MRayl, 20 dB/cm/MHz (Culjat et al. 2010: 7.38-7.8 MRayl,
            // 14-22 dB/cm/MHz).
            Medium::Tissue(TissueRole::Bone) => a(7.8, 20.0, 6.0),
            // Blood: 1.61 MRayl, 0.18 dB/cm/MHz (Culjat et al. 2010: 0.15-0.2); anechoic.
            Medium::Tissue(TissueRole::Vein | TissueRole::Artery) => a(1.61, 0.18, -40.0),
            // Aerated lung: 0.26 MRayl, 41 dB/cm/MHz (Culjat et al. 2010).
            Medium::Tissue(TissueRole::Lung) => a(0.26, 41.0, -20.0),
        }
    }
}

/// The amplitude reflection coefficient of a normal-incidence interface from impedance `z1`
/// to `z2`: `r = (Z2 − Z1)/(Z2 + Z1)`; the reflected intensity is `R = r²` and the
/// transmitted `1 − R`.
pub fn reflection(z1_mrayl: f64, z2_mrayl: f64) -> f64 {
    let s = z1_mrayl + z2_mrayl;
    if s > 0.0 {
        (z2_mrayl - z1_mrayl) / s
    } else {
        0.0
    }
}

/// Stainless steel (the needle): 45.7 MRayl (Szabo 2014, appendix B, stainless steel 347).
pub const STEEL_IMPEDANCE_MRAYL: f64 = 45.7;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reflection_of_textbook_interfaces() {
        let z = |m: Medium| m.acoustic().impedance_mrayl;
        let fat = Medium::Tissue(TissueRole::Fat);
        let muscle = Medium::Tissue(TissueRole::Muscle);
        let bone = Medium::Tissue(TissueRole::Bone);
        let lung = Medium::Tissue(TissueRole::Lung);
        // Fat/muscle: about 1 % of the intensity (Szabo 2014, table 3.2 gives 0.0108).
        let r = reflection(z(fat), z(muscle));
        assert!((r * r - 0.0108).abs() < 0.002, "{}", r * r);
        // Muscle/bone: about 40 %; soft tissue/lung: about half.
        let rb = reflection(z(muscle), z(bone));
        assert!((rb * rb - 0.41).abs() < 0.05, "{}", rb * rb);
        let rl = reflection(z(muscle), z(lung));
        assert!(rl < -0.65 && rl > -0.8, "{rl}");
        assert_eq!(reflection(1.0, 1.0), 0.0);
    }
}
