# Conda environment mirroring requirements.txt (tests/test_env_pins.py keeps the two lists equal).
name: zpt-kit
channels:
  - conda-forge
dependencies:
  - python=3.11
  - pip
  - pip:
      - torch==2.13.0
      - anny==0.6.2
      - roma==1.8.0
      - numpy==2.4.6
      - scipy==1.17.1
      - libigl==2.6.3
      - trimesh==5.2.5
      - pygltflib==1.16.5
      - rtree==1.4.1
      - fast-simplification==0.2.0
      - scikit-image==0.26.0
      - pyvista==0.49.3
      - vtk==9.7.2
      - trame==4.0.0
      - trame-vtk==2.11.17
      - trame-vuetify==3.3.0
      - trame-pyvista==0.2.3
      - trame-dataclass==2.2.2
      - trame-rca==2.11.8
      - trame-vtklocal==1.8.0
      - ipywidgets==8.1.9
      - matplotlib==3.11.2
      - pandas==3.1.2
      - tqdm==4.70.1
      - jupyterlab==4.6.7
      - ipykernel==7.4.0
      - nbformat==5.11.1
      - nbclient==0.11.0
      - pytest==9.2.0
      - ruff==0.14.10
      - nbval==0.11.0
      - -e .
