//! The embedded fonts (DejaVu Sans, `viz/fonts/`), registered once with plotters so no figure
//! asks the system for a font.

use super::*;

pub(super) static DEJAVU_SANS: &[u8] = include_bytes!("../../../viz/fonts/DejaVuSans.ttf");
pub(super) static DEJAVU_SANS_BOLD: &[u8] =
    include_bytes!("../../../viz/fonts/DejaVuSans-Bold.ttf");
/// The family every text style here (and plotters' defaults) asks for.
pub(super) const FAMILY: &str = "sans-serif";

/// Registers the embedded fonts with plotters, once per process.
pub(super) fn ensure_fonts() -> Result<(), PlotError> {
    static ONCE: Once = Once::new();
    static OK: AtomicBool = AtomicBool::new(false);
    ONCE.call_once(|| {
        let ok = register_font(FAMILY, FontStyle::Normal, DEJAVU_SANS).is_ok()
            && register_font(FAMILY, FontStyle::Bold, DEJAVU_SANS_BOLD).is_ok();
        OK.store(ok, Ordering::SeqCst);
    });
    if OK.load(Ordering::SeqCst) {
        Ok(())
    } else {
        Err(PlotError::Font)
    }
}
