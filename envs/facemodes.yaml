# For `snakemake --sdm conda`: the package and its scientific stack. The repo's own venv (make demo) is the
# tested path; this file mirrors pyproject.toml's dependencies (tests/test_environment.py holds it to them):
# conda-forge packages where conda-forge has them, the rest from PyPI through pip.
channels:
  - conda-forge
  - nodefaults
dependencies:
  - python=3.11
  - numpy>=1.26
  - scipy>=1.11
  - meshio>=5.3
  - h5py>=3.9
  - matplotlib>=3.8
  - pyyaml>=6
  - jsonschema>=4
  - pillow>=10
  - tqdm>=4.66
  - threadpoolctl>=3.1
  - calculix
  - pip
  - pip:
      - opencv-python-headless>=4.8
      - pymeshlab>=2023.12
      - pycolmap>=4.2
      - cholespy>=2
      - pypardiso>=0.4
      - --editable ..
