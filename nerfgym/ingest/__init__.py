"""A user's own data into nerfgym's formats: roads from OpenStreetMap (:mod:`.osm`), camera poses from images by
structure from motion (:mod:`.sfm`), and the world frame on the Earth they share (:mod:`.geo`)."""
