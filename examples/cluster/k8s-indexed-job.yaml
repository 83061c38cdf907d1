# A usn sweep as a Kubernetes Indexed Job: one pod per shard, with the recipe in a ConfigMap
# and a shared volume (ReadWriteMany) for the cache and the shards' output.
#
#   kubectl create configmap usn-recipe --from-file=recipe.toml=examples/recipes/cartpole-bc.toml
#   kubectl apply -f examples/cluster/k8s-indexed-job.yaml
#   kubectl wait --for=condition=complete job/usn-sweep --timeout=24h
#   # then, in a pod with the volume mounted:
#   usn merge /data/runs/cartpole-bc /data/runs/cartpole-bc/shards/shard-*-of-8
#
# Kubernetes sets JOB_COMPLETION_INDEX = 0..completions-1 in each pod; `usn run --shards N`
# reads it (shard = index + 1), so `completions` must equal N. Each pod's init container runs
# `usn prepare`: the first pods to start may collect the demonstrations (and train the expert)
# at the same time, which is safe (temporary names, then renames, in the shared cache); the
# others find the cache filled and only read it. A pod that fails is retried (backoffLimitPerIndex)
# and resumes its shard. Paths in the recipe are relative to workingDir (/data here), so its
# `experiment.output` and `cache_dir` land on the volume.
apiVersion: batch/v1
kind: Job
metadata:
  name: usn-sweep
spec:
  completionMode: Indexed
  completions: 8          # = N, the number of shards
  parallelism: 8
  backoffLimitPerIndex: 2
  template:
    spec:
      restartPolicy: Never
      initContainers:
        - name: prepare
          image: registry.example/usn:latest   # an image with the usn binary on its PATH
          workingDir: /data
          command: ["usn", "prepare", "/recipe/recipe.toml"]
          volumeMounts:
            - { name: data, mountPath: /data }
            - { name: recipe, mountPath: /recipe }
      containers:
        - name: shard
          image: registry.example/usn:latest
          workingDir: /data
          command: ["usn", "run", "/recipe/recipe.toml", "--shards", "8", "--threads", "2",
                    "--no-progress"]
          resources:
            requests: { cpu: "2", memory: 2Gi }
          volumeMounts:
            - { name: data, mountPath: /data }
            - { name: recipe, mountPath: /recipe }
      volumes:
        - name: data
          persistentVolumeClaim: { claimName: usn-data }
        - name: recipe
          configMap: { name: usn-recipe }
