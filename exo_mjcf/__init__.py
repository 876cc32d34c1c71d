"""The models mjexo ships (MJCF arms, shared includes in common/, drive files in drives/), installed
as the package data `mjexo.exo_mjcf` (mjexo.resources). No code lives here."""
