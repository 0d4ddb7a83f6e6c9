//! Fixtures shared by clem-anatomy's tests, each built once per test binary.

/// The POPI thorax CT (`ct/popi-thorax-00`, read once per test binary and shared), or `None`
/// (saying it skips) when the shared data is absent.
pub fn popi() -> Option<&'static clem_geom::Volume<f32>> {
    static CT: std::sync::OnceLock<Option<clem_geom::Volume<f32>>> = std::sync::OnceLock::new();
    CT.get_or_init(|| {
        let dir = clem_testdata::shared("ct/popi-thorax-00")?;
        Some(
            clem_io::read_dicom_series(&dir, None)
                .expect("POPI reads")
                .volume,
        )
    })
    .as_ref()
}
