"""Files and places: atomic writes, where the data and the runs live, known datasets, surface files and measured
pressure grids. Used by every stage; imports none of them."""
