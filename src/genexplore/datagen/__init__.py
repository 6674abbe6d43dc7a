"""Training and test data generation: bounce-walk exploration rollouts and snapshot data sets.

``genexplore.datagen.robots`` drives the paper's data-generation robots (potential-field
bounce walk with a lidar) and takes coverage snapshots; ``genexplore.datagen.store`` stores
them.  Submodules are imported explicitly, so importing this package stays cheap.
"""
