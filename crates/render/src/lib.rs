//! hifihead-render: see ARCHITECTURE.md. (Skeleton: filled in by its issue.)
