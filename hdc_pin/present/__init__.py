"""What a plan shows a person: primitive colours (:mod:`.style`), the arm drawn in figures
(:mod:`.drawing`), the PNG figures (:mod:`.figures`), the meshcat scene and its offline HTML
(:mod:`.scene`), the live viewer (:mod:`.viewer`) and a reachability map's pictures
(:mod:`.reach_pictures`). The only modules that import matplotlib or meshcat."""
