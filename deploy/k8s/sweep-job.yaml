# A peghole Monte Carlo sweep as a Kubernetes Indexed Job: one pod per shard.
#
#   kubectl apply -f deploy/k8s/sweep-job.yaml
#   kubectl wait --for=condition=complete job/peghole-sweep --timeout=2h
#
# Each pod runs the runs whose index is K-1 modulo N and writes one JSON line per run to the
# shared volume (`--shard auto`, docs/cluster.md): K-1 is the pod's completion index, which the
# control plane puts in JOB_COMPLETION_INDEX; N is NOT given to the pod by Kubernetes, so this
# manifest passes it as PEGHOLE_SHARD_COUNT, which must equal spec.completions. Then merge the
# files, e.g. from a pod that mounts the same volume:
#
#   peghole sweep merge /results/shard-*.jsonl
#
# The merge refuses files of different sweeps and names missing or duplicated runs. A failed
# pod is retried with the same index, and its file is rewritten from the start.
apiVersion: batch/v1
kind: Job
metadata:
  name: peghole-sweep
spec:
  completionMode: Indexed
  completions: 4                # N: keep PEGHOLE_SHARD_COUNT below equal to this
  parallelism: 4
  # A failed pod is retried with its index, at most twice (Kubernetes 1.29+, GA in 1.33).
  backoffLimitPerIndex: 2
  # The replacement starts only once the failed pod is gone, so two pods never write the same
  # shard file at once (Kubernetes 1.29+; the default replaces a pod while it terminates).
  podReplacementPolicy: Failed
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: sweep
          # An image with the peghole binary on PATH (every pod of a sweep the same build).
          image: registry.example.invalid/peghole:0.1.0
          command:
            - /bin/sh
            - -c
            - >-
              exec peghole sweep --sim --n 40 --seed 0
              --shard auto --out /results/shard-${JOB_COMPLETION_INDEX}.jsonl
          env:
            - name: PEGHOLE_SHARD_COUNT
              value: "4"        # = spec.completions
            # peghole uses every CPU it sees; match the CPU request.
            - name: RAYON_NUM_THREADS
              value: "2"
          resources:
            requests:
              cpu: "2"
              memory: 1Gi
            limits:
              memory: 1Gi
          volumeMounts:
            - name: results
              mountPath: /results
      volumes:
        - name: results
          persistentVolumeClaim:
            # A ReadWriteMany claim, so that every pod (on any node) and the merge see the files.
            claimName: peghole-sweep-results
