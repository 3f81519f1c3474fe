//! The window's layout, shared by the drawing, the mouse and the panel: where the side
//! panel is, and whether the pointer is on it.

use bevy::prelude::*;
use bevy_egui::EguiContexts;

/// Width of the side panel, logical pixels; the camera keeps the world clear of it.
pub const PANEL_WIDTH_PX: f32 = 330.0;

/// Whether the pointer is on the side panel or an egui popup.
pub fn pointer_on_ui(window: &Window, egui: &mut EguiContexts) -> bool {
    let on_panel = window
        .cursor_position()
        .is_some_and(|p| p.x >= window.width() - PANEL_WIDTH_PX);
    on_panel
        || egui
            .ctx_mut()
            .is_ok_and(|ctx| ctx.is_pointer_over_egui() || ctx.egui_is_using_pointer())
}
