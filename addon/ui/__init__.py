"""What the user sees: the sidebar panels, the viewport overlay and the preset menu."""
