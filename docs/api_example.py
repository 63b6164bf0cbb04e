import twin

result = twin.simulate(twin.song2025(), twin.Drive(speed_rpm=3500.0), duration_s=0.1)
print(result.keys()[:5], result.units["dte_m"])
columns = result.to_dict()  # a dict of arrays; result.to_pandas() with pandas installed
print(f"DTE {columns['dte_m'].mean() * 1e6:.2f} um, {columns['mesh_force_N'].max():.0f} N peak")
